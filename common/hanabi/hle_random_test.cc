#include "common/hanabi/hle_random.h"

#include <cmath>
#include <random>
#include <vector>

#include "gtest/gtest.h"

namespace hanabi {
namespace {

// A random deck state: some card types exhausted, counts of 0-3.
std::vector<uint8_t> RandomCounts(std::mt19937* gen, int num_types, int* total) {
  std::vector<uint8_t> counts(kCountsBuffer, 0);  // zero padding past num_types
  do {
    *total = 0;
    for (int i = 0; i < num_types; ++i) {
      uint8_t& c = counts[i];
      c = static_cast<uint8_t>((*gen)() % 4);
      if ((*gen)() % 3 == 0) c = 0;
      *total += c;
    }
  } while (*total == 0);
  return counts;
}

TEST(HleRandomTest, Mt19937MatchesTheStandardEngine) {
  for (uint32_t seed : {0u, 1u, 5489u, 0xffffffffu}) {
    Mt19937 ours(seed);
    std::mt19937 theirs(seed);
    for (int i = 0; i < 5000; ++i) ASSERT_EQ(ours(), theirs()) << "seed " << seed << " draw " << i;
  }
}

TEST(HleRandomTest, SampleCardTypeMatchesLibstdcxxDiscreteDistribution) {
  // HLE's PickRandomChance: a discrete_distribution over the non-zero types, weighted by
  // count / total. This machine's libstdc++ is the reference the traces were recorded with.
  std::mt19937 gen(7);
  for (int trial = 0; trial < 20000; ++trial) {
    int total = 0;
    const int num_types = 1 + static_cast<int>(gen() % 25);
    const std::vector<uint8_t> counts = RandomCounts(&gen, num_types, &total);
    std::vector<double> weights;
    std::vector<int> types;
    for (int i = 0; i < num_types; ++i) {
      if (counts[i] > 0) {
        weights.push_back(static_cast<double>(counts[i]) / total);
        types.push_back(i);
      }
    }
    const uint32_t seed = gen();
    Mt19937 ours(seed);
    std::mt19937 theirs(seed);
    std::discrete_distribution<std::mt19937::result_type> dist(weights.begin(), weights.end());
    for (int draw = 0; draw < 5; ++draw) {
      const int expected = types[dist(theirs)];
      ASSERT_EQ(SampleCardType(counts.data(), num_types, total, &ours), expected)
          << "trial " << trial << " draw " << draw;
    }
    ASSERT_EQ(ours(), theirs()) << "different number of random draws consumed, trial " << trial;
  }
}

TEST(HleRandomTest, NoDrawWhenOneCardTypeRemains) {
  const uint8_t counts[kCountsBuffer] = {0, 0, 2, 0, 0};
  Mt19937 rng(3), untouched(3);
  EXPECT_EQ(SampleCardType(counts, 5, 2, &rng), 2);
  EXPECT_EQ(rng, untouched);
}

TEST(HleRandomTest, FastPathEqualsReferenceAtAndAroundEveryBoundary) {
  // Uniform draws exactly on, and one ulp either side of, every prefix boundary k / total:
  // the cases where the integer shortcut has to defer to the exact double computation.
  std::mt19937 gen(11);
  for (int trial = 0; trial < 2000; ++trial) {
    int total = 0;
    const std::vector<uint8_t> counts = RandomCounts(&gen, 25, &total);
    int nonzero = 0;
    for (uint8_t c : counts) nonzero += c > 0;
    if (nonzero < 2) continue;
    for (int k = 0; k <= total; ++k) {
      const double boundary = static_cast<double>(k) / total;
      for (double p : {std::nextafter(boundary, 0.0), boundary, std::nextafter(boundary, 1.0)}) {
        if (p < 0.0 || p >= 1.0) continue;
        ASSERT_EQ(CardTypeForUniform(counts.data(), 25, total, p),
                  CardTypeForUniformReference(counts.data(), 25, total, p))
            << "total " << total << " p " << p;
      }
    }
    for (int i = 0; i < 200; ++i) {
      const double p = std::generate_canonical<double, 53>(gen);
      ASSERT_EQ(CardTypeForUniform(counts.data(), 25, total, p),
                CardTypeForUniformReference(counts.data(), 25, total, p));
    }
  }
}

TEST(HleRandomTest, SampleUniformIntMatchesLibstdcxxUniformIntDistribution) {
  for (int n = 1; n <= 5; ++n) {
    Mt19937 ours(100 + n);
    std::mt19937 theirs(100 + n);
    std::uniform_int_distribution<std::mt19937::result_type> dist(0, n - 1);
    for (int i = 0; i < 100000; ++i) {
      ASSERT_EQ(SampleUniformInt(n, &ours), static_cast<int>(dist(theirs))) << "n " << n;
    }
    EXPECT_EQ(ours(), theirs());
  }
}

}  // namespace
}  // namespace hanabi
