// The two random draws HLE makes, reproduced bit for bit without the standard library's
// distributions (whose algorithms differ between standard libraries and versions).
//
// HLE deals with `std::discrete_distribution` and picks a random start player with
// `std::uniform_int_distribution`, both from libstdc++ (GCC >= 11) driven by one std::mt19937
// per game object. The functions here consume the same number of 32-bit draws and return the
// same values, so the same seed gives the same deals as HLE.
#ifndef HANABI_SAD_COMMON_HANABI_HLE_RANDOM_H_
#define HANABI_SAD_COMMON_HANABI_HLE_RANDOM_H_

#include <array>
#include <cstdint>

namespace hanabi {

// The 32-bit Mersenne Twister, the exact sequence of std::mt19937 (the standard fixes its
// algorithm), with 32-bit state words and the twist done a block at a time: libstdc++ keeps
// 64-bit words and runs about three times slower here, and dealing draws two numbers a card.
class Mt19937 {
 public:
  using result_type = uint32_t;
  explicit Mt19937(uint32_t seed = 5489u) { Seed(seed); }
  void Seed(uint32_t seed);
  uint32_t operator()() {
    if (index_ >= kN) Twist();
    uint32_t y = state_[index_++];
    y ^= y >> 11;
    y ^= (y << 7) & 0x9d2c5680u;
    y ^= (y << 15) & 0xefc60000u;
    y ^= y >> 18;
    return y;
  }
  static constexpr uint32_t min() { return 0; }
  static constexpr uint32_t max() { return 0xffffffffu; }
  bool operator==(const Mt19937& other) const {
    return index_ == other.index_ && state_ == other.state_;
  }

 private:
  static constexpr int kN = 624;
  static constexpr int kM = 397;
  void Twist();
  std::array<uint32_t, kN> state_;
  int index_ = kN;
};

// Picks a card type from the deck as HLE's PickRandomChance does: the outcomes are the types
// with a non-zero count, weighted by count / total. `counts[i]` is the number of cards of type
// i left, for i < num_types, in a buffer of kCountsBuffer bytes whose other bytes are zero;
// `total` (> 0) is their sum. With a single type left no random number is drawn; otherwise two.
inline constexpr int kCountsBuffer = 32;
int SampleCardType(const uint8_t* counts, int num_types, int total, Mt19937* rng);

// The card type for a given uniform draw p in [0, 1) (libstdc++'s generate_canonical of the two
// 32-bit draws), over at least two non-zero types. CardTypeForUniformReference computes it the
// long way, exactly as libstdc++ does (normalised partial sums in double, lower_bound);
// CardTypeForUniform decides by integer prefix sums and falls back to the long way only next
// to a boundary, and returns the same type for every input. Both are exposed for tests.
int CardTypeForUniform(const uint8_t* counts, int num_types, int total, double p);
int CardTypeForUniformReference(const uint8_t* counts, int num_types, int total, double p);

// libstdc++'s std::uniform_int_distribution<unsigned long>(0, n - 1) over a 32-bit engine:
// Lemire's nearly-divisionless method on a 64-bit product.
int SampleUniformInt(int n, Mt19937* rng);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_HLE_RANDOM_H_
