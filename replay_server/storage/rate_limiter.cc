#include "replay_server/storage/rate_limiter.h"

namespace hanabi::replay {

double RateLimiter::MinDiff() const {
  return options_.samples_per_insert * options_.min_size_to_sample - options_.tolerance;
}

double RateLimiter::MaxDiff() const {
  return options_.samples_per_insert * options_.min_size_to_sample + options_.tolerance;
}

bool RateLimiter::CanInsert(int64_t inserted, int64_t sampled, int64_t size) const {
  if (!enabled() || size < options_.min_size_to_sample) return true;
  return (inserted + 1) * options_.samples_per_insert - sampled <= MaxDiff();
}

bool RateLimiter::CanSample(int64_t inserted, int64_t sampled, int64_t size, int batch) const {
  if (size < options_.min_size_to_sample) return false;
  if (!enabled()) return true;
  return inserted * options_.samples_per_insert - (sampled + batch) >= MinDiff();
}

}  // namespace hanabi::replay
