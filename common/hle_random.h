// The two random draws HLE makes, reproduced bit for bit without the standard library's
// distributions (whose algorithms differ between standard libraries and versions).
//
// HLE deals with `std::discrete_distribution` and picks a random start player with
// `std::uniform_int_distribution`, both from libstdc++ (GCC >= 11) driven by one std::mt19937
// per game object. The functions here consume the same number of 32-bit draws and return the
// same values, so the same seed gives the same deals as HLE.
#ifndef HANABI_SAD_COMMON_HLE_RANDOM_H_
#define HANABI_SAD_COMMON_HLE_RANDOM_H_

#include <cstdint>
#include <random>

namespace hanabi {

// Picks a card type from the deck's counts (`counts[i]` copies of type i, `total` their sum,
// > 0) as HLE's PickRandomChance does: the outcomes are the types with a non-zero count,
// weighted by count / total. With a single type left no random number is drawn; otherwise two.
int SampleCardType(const uint8_t* counts, int num_types, int total, std::mt19937* rng);

// The card type for a given uniform draw p in [0, 1) (libstdc++'s generate_canonical of the two
// 32-bit draws), over at least two non-zero types. CardTypeForUniformReference computes it the
// long way, exactly as libstdc++ does (normalised partial sums in double, lower_bound);
// CardTypeForUniform decides by integer prefix sums and falls back to the long way only next
// to a boundary, and returns the same type for every input. Both are exposed for tests.
int CardTypeForUniform(const uint8_t* counts, int num_types, int total, double p);
int CardTypeForUniformReference(const uint8_t* counts, int num_types, int total, double p);

// libstdc++'s std::uniform_int_distribution<unsigned long>(0, n - 1) over a std::mt19937:
// Lemire's nearly-divisionless method on a 64-bit product.
int SampleUniformInt(int n, std::mt19937* rng);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HLE_RANDOM_H_
