#include "common/hle_random.h"

#include <cmath>

#include "common/hanabi_game.h"

namespace hanabi {
namespace {

// libstdc++'s generate_canonical<double, 53> over a 32-bit engine: two draws, low word first.
double Canonical53(std::mt19937* rng) {
  const double low = static_cast<double>((*rng)());
  const double high = static_cast<double>((*rng)());
  double p = (low + high * 4294967296.0) / 18446744073709551616.0;
  if (p >= 1.0) p = std::nextafter(1.0, 0.0);
  return p;
}

int CountNonZero(const uint8_t* counts, int num_types, int* only) {
  int n = 0;
  for (int i = 0; i < num_types; ++i) {
    if (counts[i] > 0) {
      *only = i;
      ++n;
    }
  }
  return n;
}

}  // namespace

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
  const double nearest = std::nearbyint(scaled);
  if (std::fabs(scaled - nearest) < 1e-9) {
    return CardTypeForUniformReference(counts, num_types, total, p);
  }
  // The answer is the first type whose prefix count exceeds `scaled`.
  const int threshold = static_cast<int>(scaled);  // floor, scaled >= 0
  int prefix = 0;
  int last = 0;
  for (int i = 0; i < num_types; ++i) {
    if (counts[i] == 0) continue;
    prefix += counts[i];
    last = i;
    if (prefix > threshold) return i;
  }
  return last;
}

int SampleCardType(const uint8_t* counts, int num_types, int total, std::mt19937* rng) {
  int only = 0;
  if (CountNonZero(counts, num_types, &only) < 2) return only;
  return CardTypeForUniform(counts, num_types, total, Canonical53(rng));
}

int SampleUniformInt(int n, std::mt19937* rng) {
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
