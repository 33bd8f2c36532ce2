// Reverb's SampleToInsertRatio rate limiter, as arithmetic on the replay's counters: with
// samples_per_insert s > 0, the difference d = inserted * s - sampled must stay within
// [s * min_size - tolerance, s * min_size + tolerance]. An insert that would push d above the
// band waits (sampling is behind), a sample that would push it below waits (inserting is
// behind). Until the buffer holds min_size_to_sample episodes inserts always pass and samples
// never do (the warm-up). s = 0: off, inserts always pass and samples only wait for the
// warm-up. The ReplayBuffer does the waiting; this class only decides.
#ifndef HANABI_SAD_REPLAY_SERVER_RATE_LIMITER_H_
#define HANABI_SAD_REPLAY_SERVER_RATE_LIMITER_H_

#include <cstdint>

namespace hanabi::replay {

struct RateLimiterOptions {
  double samples_per_insert = 0;  // 0: off
  // Half the band's width, in samples; must be at least batch + samples_per_insert, or a
  // batch of that size and the next insert could each wait for the other.
  double tolerance = 1024;
  int64_t min_size_to_sample = 1;
};

class RateLimiter {
 public:
  explicit RateLimiter(const RateLimiterOptions& options) : options_(options) {}

  bool enabled() const { return options_.samples_per_insert > 0; }
  // One more insert, given `inserted` so far, `sampled` so far and the buffer's `size`.
  bool CanInsert(int64_t inserted, int64_t sampled, int64_t size) const;
  // A batch of `batch` samples.
  bool CanSample(int64_t inserted, int64_t sampled, int64_t size, int batch) const;

 private:
  double MinDiff() const;
  double MaxDiff() const;

  RateLimiterOptions options_;
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_RATE_LIMITER_H_
