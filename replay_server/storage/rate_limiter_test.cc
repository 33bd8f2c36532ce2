#include "replay_server/storage/rate_limiter.h"

#include "gtest/gtest.h"

namespace hanabi::replay {
namespace {

// samples_per_insert 2, tolerance 10, warm-up 5: the band for 2 * inserted - sampled is
// [2 * 5 - 10, 2 * 5 + 10] = [0, 20].
RateLimiter Limiter() { return RateLimiter({2.0, 10.0, 5}); }

TEST(RateLimiterTest, TheWarmUpAdmitsEveryInsertAndNoSample) {
  const RateLimiter limiter = Limiter();
  for (int64_t i = 0; i < 5; ++i) {
    EXPECT_TRUE(limiter.CanInsert(i, 0, i)) << i;
    EXPECT_FALSE(limiter.CanSample(i, 0, i, 1)) << i;
  }
  EXPECT_TRUE(limiter.CanSample(5, 0, 5, 1));
}

TEST(RateLimiterTest, InsertsWaitAboveTheBandAndSamplesBelowIt) {
  const RateLimiter limiter = Limiter();
  // 10 inserted, nothing sampled: 2 * 11 - 0 = 22 > 20, the 11th insert waits.
  EXPECT_TRUE(limiter.CanInsert(9, 0, 9));
  EXPECT_FALSE(limiter.CanInsert(10, 0, 10));
  // Sampling 2 makes room for one more insert: 2 * 11 - 2 = 20.
  EXPECT_TRUE(limiter.CanInsert(10, 2, 10));
  // Samples: 2 * 10 - (sampled + batch) must stay >= 0.
  EXPECT_TRUE(limiter.CanSample(10, 12, 10, 8));
  EXPECT_FALSE(limiter.CanSample(10, 12, 10, 9));
  // A full buffer (size at capacity, inserts still counted) keeps the same arithmetic.
  EXPECT_FALSE(limiter.CanSample(100, 200, 16, 1));
  EXPECT_TRUE(limiter.CanSample(101, 200, 16, 2));
}

TEST(RateLimiterTest, HeldToTheBandTheRatioApproachesTheTarget) {
  const RateLimiter limiter = Limiter();
  int64_t inserted = 0, sampled = 0;
  // An inserter far faster than the sampler: it inserts whenever admitted, the sampler draws
  // batches of 4 whenever it may.
  for (int round = 0; round < 10000; ++round) {
    while (limiter.CanInsert(inserted, sampled, inserted)) ++inserted;
    if (limiter.CanSample(inserted, sampled, inserted, 4)) sampled += 4;
  }
  EXPECT_NEAR(static_cast<double>(sampled) / inserted, 2.0, 0.01);
  const double diff = 2.0 * inserted - sampled;
  EXPECT_GE(diff, 0);
  EXPECT_LE(diff, 20);
}

TEST(RateLimiterTest, OffAdmitsEverythingAfterTheWarmUp) {
  const RateLimiter off({0.0, 10.0, 5});
  EXPECT_FALSE(off.enabled());
  EXPECT_TRUE(off.CanInsert(1000000, 0, 5));
  EXPECT_FALSE(off.CanSample(4, 0, 4, 1));
  EXPECT_TRUE(off.CanSample(5, 1000000, 5, 64));
}

}  // namespace
}  // namespace hanabi::replay
