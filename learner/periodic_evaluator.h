// The learner's periodic greedy evaluation, off the training thread: the training thread
// hands over a snapshot of the online network's weights every learner.eval_interval updates;
// this object's thread plays learner.eval_games greedy games with it and reports the result.
// A snapshot handed over while one is still being evaluated waits; a newer one replaces it.
#ifndef HANABI_SAD_LEARNER_PERIODIC_EVALUATOR_H_
#define HANABI_SAD_LEARNER_PERIODIC_EVALUATOR_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/model/r2d2_net.h"
#include "proto/learner_service.pb.h"
#include "proto/run_config.pb.h"

namespace hanabi::learner {

class PeriodicEvaluator {
 public:
  using Done = std::function<void(const hanabi_sad::Evaluation&)>;
  // Errors as NetOptionsFor / DeviceFor for the config's network and learner.device.
  static absl::StatusOr<std::unique_ptr<PeriodicEvaluator>> Create(
      const hanabi_sad::RunConfig& config, Done done);
  ~PeriodicEvaluator();  // cancels an evaluation in progress and joins

  // Copies `net`'s weights (on the caller's thread) for evaluation at update `update`.
  void Submit(R2d2Net& net, int64_t update);
  // Blocks until nothing is waiting or being evaluated (tests).
  void WaitIdle();

 private:
  PeriodicEvaluator(const hanabi_sad::RunConfig& config, R2d2Net net, Done done);
  void Loop();

  struct Snapshot {
    std::vector<hanabi_sad::NamedTensor> weights;
    int64_t update = 0;
  };
  const hanabi_sad::RunConfig config_;
  R2d2Net net_;
  const Done done_;
  const absl::Time start_ = absl::Now();
  std::atomic<bool> cancel_{false};
  absl::Mutex mu_;
  std::optional<Snapshot> waiting_ ABSL_GUARDED_BY(mu_);
  bool busy_ ABSL_GUARDED_BY(mu_) = false;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_PERIODIC_EVALUATOR_H_
