#include "common/hanabi/hle_random.h"

#include <cmath>
#include <cstring>

#include "common/hanabi/hanabi_game.h"

namespace hanabi {
namespace {

// libstdc++'s generate_canonical<double, 53> over a 32-bit engine: two draws, low word first.
double Canonical53(Mt19937* rng) {
  const double low = static_cast<double>((*rng)());
  const double high = static_cast<double>((*rng)());
  double p = (low + high * 4294967296.0) / 18446744073709551616.0;
  if (p >= 1.0) p = std::nextafter(1.0, 0.0);
  return p;
}

}  // namespace

void Mt19937::Seed(uint32_t seed) {
  state_[0] = seed;
  for (int i = 1; i < kN; ++i) {
    state_[i] = 1812433253u * (state_[i - 1] ^ (state_[i - 1] >> 30)) + static_cast<uint32_t>(i);
  }
  index_ = kN;
}

void Mt19937::Twist() {
  constexpr uint32_t kUpper = 0x80000000u;
  constexpr uint32_t kLower = 0x7fffffffu;
  constexpr uint32_t kMatrix = 0x9908b0dfu;
  uint32_t* x = state_.data();
  // The same recurrence as the standard's, split so each loop reads only words it does not
  // write (the compiler vectorizes them).
  for (int i = 0; i < kN - kM; ++i) {
    const uint32_t y = (x[i] & kUpper) | (x[i + 1] & kLower);
    x[i] = x[i + kM] ^ (y >> 1) ^ (kMatrix & (0u - (y & 1u)));
  }
  for (int i = kN - kM; i < kN - 1; ++i) {
    const uint32_t y = (x[i] & kUpper) | (x[i + 1] & kLower);
    x[i] = x[i + kM - kN] ^ (y >> 1) ^ (kMatrix & (0u - (y & 1u)));
  }
  const uint32_t y = (x[kN - 1] & kUpper) | (x[0] & kLower);
  x[kN - 1] = x[kM - 1] ^ (y >> 1) ^ (kMatrix & (0u - (y & 1u)));
  index_ = 0;
}

int CardTypeForUniformReference(const uint8_t* counts, int num_types, int total, double p) {
  double probs[kMaxCardTypes];
  int types[kMaxCardTypes];
  int n = 0;
  for (int i = 0; i < num_types; ++i) {
    if (counts[i] > 0) {
      probs[n] = static_cast<double>(counts[i]) / static_cast<double>(total);
      types[n++] = i;
    }
  }
  double sum = 0.0;
  for (int k = 0; k < n; ++k) sum += probs[k];
  double cumulative = 0.0;
  for (int k = 0; k + 1 < n; ++k) {
    cumulative += probs[k] / sum;
    if (!(cumulative < p)) return types[k];
  }
  return types[n - 1];  // libstdc++ sets the last partial sum to exactly 1.
}

int CardTypeForUniform(const uint8_t* counts, int num_types, int total, double p) {
  // The exact partial sums differ from the rational prefix / total by a few ulps (< 1e-13 for
  // 25 terms). Decide by integer prefix sums, and fall back to the exact computation only when
  // p * total lies so close to an integer that rounding could change the answer.
  const double scaled = p * static_cast<double>(total);
  const int threshold = static_cast<int>(scaled);  // floor, scaled >= 0
  const double fraction = scaled - threshold;
  if (fraction < 1e-9 || fraction > 1.0 - 1e-9) {
    return CardTypeForUniformReference(counts, num_types, total, p);
  }
  // The answer is the first type whose prefix count exceeds `threshold`; prefixes only grow,
  // so it is the number of types whose prefix does not. Counted without branches (the
  // stopping point is random), eight byte lanes at a time: multiplying by 0x01..01 turns the
  // lanes into their prefix sums (at most 50, so no lane overflows), and (0x80 | t) - prefix
  // keeps bit 7 exactly where prefix <= t. Padding lanes hold the total, never <= threshold.
  constexpr uint64_t kOnes = 0x0101010101010101ull;
  const uint64_t t_lanes = (0x80ull | static_cast<uint64_t>(threshold)) * kOnes;
  uint64_t carry = 0;
  int index = 0;
  for (int word = 0; word < kCountsBuffer / 8; ++word) {
    uint64_t lanes;
    std::memcpy(&lanes, counts + 8 * word, sizeof(lanes));
    const uint64_t prefix = lanes * kOnes + carry * kOnes;
    const uint64_t le = ((t_lanes - prefix) >> 7) & kOnes;
    index += static_cast<int>((le * kOnes) >> 56);
    carry = prefix >> 56;
  }
  return index;
}

int SampleCardType(const uint8_t* counts, int num_types, int total, Mt19937* rng) {
  // No type has more than 3 copies, so with more than 3 cards left at least two types remain.
  if (total <= 3) {
    int types = 0;
    int only = 0;
    for (int i = 0; i < num_types; ++i) {
      if (counts[i] > 0) {
        only = i;
        ++types;
      }
    }
    if (types < 2) return only;
  }
  return CardTypeForUniform(counts, num_types, total, Canonical53(rng));
}

int SampleUniformInt(int n, Mt19937* rng) {
  const uint32_t range = static_cast<uint32_t>(n);
  uint64_t product = static_cast<uint64_t>((*rng)()) * range;
  uint32_t low = static_cast<uint32_t>(product);
  if (low < range) {
    const uint32_t threshold = (0u - range) % range;
    while (low < threshold) {
      product = static_cast<uint64_t>((*rng)()) * range;
      low = static_cast<uint32_t>(product);
    }
  }
  return static_cast<int>(product >> 32);
}

}  // namespace hanabi
