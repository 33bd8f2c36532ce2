#include "replay_server/storage/priority_sum_tree.h"

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "gtest/gtest.h"

namespace hanabi::replay {
namespace {

PrioritySumTree TreeWithWeights(const std::vector<double>& weights) {
  PrioritySumTree tree(static_cast<int>(weights.size()));
  for (int i = 0; i < static_cast<int>(weights.size()); ++i) {
    EXPECT_TRUE(tree.Set(i, weights[i]).ok());
  }
  return tree;
}

// The slot a linear scan of prefix sums gives: the reference for Find.
int BruteForceFind(const std::vector<double>& weights, double mass) {
  double prefix = 0.0;
  int last_non_zero = -1;
  for (int i = 0; i < static_cast<int>(weights.size()); ++i) {
    if (weights[i] > 0.0) last_non_zero = i;
    if (weights[i] > 0.0 && mass < prefix + weights[i]) return i;
    prefix += weights[i];
  }
  return last_non_zero;
}

TEST(PrioritySumTreeTest, FindHonoursExactPrefixBoundaries) {
  const PrioritySumTree tree = TreeWithWeights({1, 0, 2, 3});
  EXPECT_EQ(tree.Total(), 6.0);
  EXPECT_EQ(tree.Find(0.0), 0);
  EXPECT_EQ(tree.Find(0.999), 0);
  EXPECT_EQ(tree.Find(std::nextafter(1.0, 0.0)), 0);
  EXPECT_EQ(tree.Find(1.0), 2);
  EXPECT_EQ(tree.Find(2.999), 2);
  EXPECT_EQ(tree.Find(3.0), 3);
  EXPECT_EQ(tree.Find(5.999), 3);
  EXPECT_EQ(tree.Find(std::nextafter(6.0, 0.0)), 3);
}

TEST(PrioritySumTreeTest, FindReturnsLastNonZeroSlotWhenMassReachesTotal) {
  const PrioritySumTree tree = TreeWithWeights({1, 2, 3, 0, 0});
  EXPECT_EQ(tree.Find(6.0), 2);
  EXPECT_EQ(tree.Find(6.5), 2);
  EXPECT_EQ(tree.Find(std::numeric_limits<double>::infinity()), 2);
}

TEST(PrioritySumTreeTest, FindMatchesLinearScanForEveryCapacityWhenWeightsAreIntegers) {
  // Integer weights keep every sum exact, so tree and scan must agree at every boundary.
  std::mt19937_64 rng(11);
  for (int capacity = 1; capacity <= 40; ++capacity) {
    std::vector<double> weights(capacity);
    for (double& w : weights) w = static_cast<double>(rng() % 4);
    weights[rng() % capacity] = 1.0;  // Total() > 0
    const PrioritySumTree tree = TreeWithWeights(weights);
    for (double mass = 0.0; mass <= tree.Total() + 1.0; mass += 0.5) {
      const int slot = tree.Find(mass);
      ASSERT_EQ(slot, BruteForceFind(weights, mass)) << "capacity " << capacity << " mass " << mass;
      ASSERT_GT(tree.Get(slot), 0.0);
    }
  }
}

TEST(PrioritySumTreeTest, FindNeverReturnsZeroWeightSlotWhenMostWeightsAreZero) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  PrioritySumTree tree(1000);
  for (int i = 0; i < 1000; i += 97) ASSERT_TRUE(tree.Set(i, 1e-3 + unit(rng)).ok());
  ASSERT_TRUE(tree.Set(999, 1e-300).ok());  // a weight too small to move any sum
  for (int draw = 0; draw < 100000; ++draw) {
    const int slot = tree.Find(unit(rng) * tree.Total());
    ASSERT_GT(tree.Get(slot), 0.0) << "slot " << slot;
  }
}

TEST(PrioritySumTreeTest, TotalMatchesBruteForceSumAfterRandomSets) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const int capacity = 1000;
  PrioritySumTree tree(capacity);
  std::vector<double> weights(capacity, 0.0);
  for (int step = 0; step < 100000; ++step) {
    const int slot = static_cast<int>(rng() % capacity);
    weights[slot] = std::pow(10.0, 6.0 * unit(rng) - 3.0);  // 1e-3 to 1e3
    ASSERT_TRUE(tree.Set(slot, weights[slot]).ok());
    if (step % 1000 == 0) {
      long double sum = 0.0L;
      for (double w : weights) sum += w;
      ASSERT_NEAR(tree.Total(), static_cast<double>(sum), 1e-9 * static_cast<double>(sum));
    }
  }
  for (int i = 0; i < capacity; ++i) ASSERT_EQ(tree.Get(i), weights[i]);
}

TEST(PrioritySumTreeTest, TotalDoesNotDriftAfterMillionUpdates) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const int capacity = 777;
  PrioritySumTree tree(capacity);
  std::vector<double> weights(capacity, 0.0);
  for (int step = 0; step < 1000000; ++step) {
    const int slot = static_cast<int>(rng() % capacity);
    // Occasional huge weights: a delta-updated tree would lose the small ones' bits for good.
    weights[slot] = (step % 1000 == 0) ? 1e12 * unit(rng) : unit(rng);
    ASSERT_TRUE(tree.Set(slot, weights[slot]).ok());
  }
  long double sum = 0.0L;
  for (double w : weights) sum += w;
  EXPECT_NEAR(tree.Total(), static_cast<double>(sum), 1e-9 * static_cast<double>(sum));
  // Back to small weights only: the total must follow, and reach exactly 0 when all are 0.
  for (int i = 0; i < capacity; ++i) ASSERT_TRUE(tree.Set(i, i % 2 == 0 ? 0.5 : 0.0).ok());
  EXPECT_EQ(tree.Total(), 0.5 * ((capacity + 1) / 2));
  for (int i = 0; i < capacity; ++i) ASSERT_TRUE(tree.Set(i, 0.0).ok());
  EXPECT_EQ(tree.Total(), 0.0);
}

TEST(PrioritySumTreeTest, SamplingFrequenciesMatchWeightsWhenCapacityIsNotPowerOfTwo) {
  const std::vector<double> weights = {3.0, 0.0, 1.0, 5.0, 2.5, 0.5, 4.0};
  const PrioritySumTree tree = TreeWithWeights(weights);
  std::mt19937_64 rng(42);
  const int draws = 200000;
  std::vector<int> counts(weights.size(), 0);
  for (int i = 0; i < draws; ++i) ++counts[tree.SampleStratified(1, rng)[0]];
  for (int slot = 0; slot < static_cast<int>(weights.size()); ++slot) {
    const double p = weights[slot] / tree.Total();
    const double sd = std::sqrt(draws * p * (1.0 - p));
    EXPECT_NEAR(counts[slot], draws * p, 4.0 * sd + 1e-12) << "slot " << slot;
  }
  EXPECT_EQ(counts[1], 0);
}

TEST(PrioritySumTreeTest, SampleStratifiedReturnsEverySlotOnceWhenWeightsAreEqual) {
  std::mt19937_64 rng(1);
  for (int batch : {1, 7, 32, 100}) {
    const PrioritySumTree tree = TreeWithWeights(std::vector<double>(batch, 0.25));
    for (int round = 0; round < 100; ++round) {
      const std::vector<int> slots = tree.SampleStratified(batch, rng);
      ASSERT_EQ(static_cast<int>(slots.size()), batch);
      for (int i = 0; i < batch; ++i) ASSERT_EQ(slots[i], i) << "batch " << batch;
    }
  }
}

TEST(PrioritySumTreeTest, SampleStratifiedDrawLandsInItsSegment) {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<double> weights(50);
  for (double& w : weights) w = unit(rng) < 0.2 ? 0.0 : unit(rng);
  const PrioritySumTree tree = TreeWithWeights(weights);
  std::vector<double> prefix(weights.size() + 1, 0.0);
  for (size_t i = 0; i < weights.size(); ++i) prefix[i + 1] = prefix[i] + weights[i];
  const int batch = 16;
  const double segment = tree.Total() / batch;
  for (int round = 0; round < 1000; ++round) {
    const std::vector<int> slots = tree.SampleStratified(batch, rng);
    ASSERT_EQ(static_cast<int>(slots.size()), batch);
    for (int i = 0; i < batch; ++i) {
      // The slot's interval [prefix, prefix + weight) must meet segment i.
      const int s = slots[i];
      ASSERT_GT(weights[s], 0.0);
      ASSERT_LT(prefix[s], (i + 1) * segment * (1 + 1e-12)) << "segment " << i;
      ASSERT_GT(prefix[s + 1], i * segment * (1 - 1e-12)) << "segment " << i;
      if (i > 0) {
        ASSERT_LE(slots[i - 1], s);
      }
    }
  }
}

TEST(PrioritySumTreeTest, SetRejectsOutOfRangeSlotAndLeavesTreeUnchanged) {
  PrioritySumTree tree = TreeWithWeights({1, 2, 3});
  for (int slot : {-1, 3, 1000}) {
    const absl::Status status = tree.Set(slot, 1.0);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(std::string(status.message()).find("slot " + std::to_string(slot)), std::string::npos)
        << status;
  }
  EXPECT_EQ(tree.Total(), 6.0);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(tree.Get(i), i + 1.0);
}

TEST(PrioritySumTreeTest, SetRejectsNegativeNanAndInfiniteWeightsAndLeavesTreeUnchanged) {
  PrioritySumTree tree = TreeWithWeights({1, 2, 3});
  const double inf = std::numeric_limits<double>::infinity();
  const double bad_weights[] = {-1.0, -1e-300, std::nan(""), inf, -inf};
  for (double weight : bad_weights) {
    const absl::Status status = tree.Set(1, weight);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << weight;
    const std::string message(status.message());
    EXPECT_NE(message.find("slot 1"), std::string::npos) << message;
    EXPECT_NE(message.find("weight"), std::string::npos) << message;
    EXPECT_EQ(tree.Get(1), 2.0);
    EXPECT_EQ(tree.Total(), 6.0);
  }
  EXPECT_NE(std::string(tree.Set(0, -2.5).message()).find("-2.5"), std::string::npos);
  EXPECT_TRUE(tree.Set(1, -0.0).ok());  // negative zero is zero
  EXPECT_EQ(tree.Total(), 4.0);
}

TEST(PrioritySumTreeTest, SetRefusesAWeightThatWouldMakeTheTotalOverflow) {
  PrioritySumTree tree(4);
  ASSERT_TRUE(tree.Set(0, 1e308).ok());
  ASSERT_TRUE(tree.Set(1, 2.0).ok());
  const absl::Status s = tree.Set(2, 1e308);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(tree.Get(2), 0.0);
  EXPECT_EQ(tree.Total(), 1e308 + 2.0);
  EXPECT_TRUE(std::isfinite(tree.Total()));
}

TEST(PrioritySumTreeTest, WorksWhenCapacityIsOne) {
  PrioritySumTree tree(1);
  EXPECT_EQ(tree.capacity(), 1);
  EXPECT_EQ(tree.Total(), 0.0);
  ASSERT_TRUE(tree.Set(0, 2.5).ok());
  EXPECT_EQ(tree.Get(0), 2.5);
  EXPECT_EQ(tree.Total(), 2.5);
  EXPECT_EQ(tree.Find(0.0), 0);
  EXPECT_EQ(tree.Find(2.4), 0);
  EXPECT_EQ(tree.Find(2.5), 0);
  std::mt19937_64 rng(0);
  EXPECT_EQ(tree.SampleStratified(4, rng), std::vector<int>(4, 0));
  EXPECT_EQ(tree.Set(1, 1.0).code(), absl::StatusCode::kInvalidArgument);
}

TEST(PrioritySumTreeTest, ClearSetsEveryWeightToZero) {
  PrioritySumTree tree = TreeWithWeights({1, 2, 3, 4, 5});
  tree.Clear();
  EXPECT_EQ(tree.capacity(), 5);
  EXPECT_EQ(tree.Total(), 0.0);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(tree.Get(i), 0.0);
  ASSERT_TRUE(tree.Set(3, 1.0).ok());
  EXPECT_EQ(tree.Total(), 1.0);
  EXPECT_EQ(tree.Find(0.5), 3);
}

}  // namespace
}  // namespace hanabi::replay
