#include "learner/periodic_evaluator.h"

#include <utility>

#include "common/base/status_macros.h"
#include "common/model/evaluation.h"
#include "common/model/model_weights.h"
#include "common/model/net_options.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {

absl::StatusOr<std::unique_ptr<PeriodicEvaluator>> PeriodicEvaluator::Create(
    const hanabi_sad::RunConfig& config, Done done) {
  ASSIGN_OR_RETURN(auto options, NetOptionsFor(config));
  ASSIGN_OR_RETURN(auto device, DeviceFor(config.learner().device(), "learner.device"));
  R2d2Net net(options);
  net->to(device);
  net->eval();
  return std::unique_ptr<PeriodicEvaluator>(
      new PeriodicEvaluator(config, std::move(net), std::move(done)));
}

PeriodicEvaluator::PeriodicEvaluator(const hanabi_sad::RunConfig& config, R2d2Net net, Done done)
    : config_(config), net_(std::move(net)), done_(std::move(done)) {
  thread_ = std::thread([this] { Loop(); });
}

PeriodicEvaluator::~PeriodicEvaluator() {
  cancel_ = true;
  {
    absl::MutexLock lock(&mu_);
    stop_ = true;
  }
  thread_.join();
}

void PeriodicEvaluator::Submit(R2d2Net& net, int64_t update) {
  Snapshot snapshot{ExportWeights(net), update};
  absl::MutexLock lock(&mu_);
  waiting_ = std::move(snapshot);
}

void PeriodicEvaluator::WaitIdle() {
  absl::MutexLock lock(&mu_);
  auto idle = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return !waiting_ && !busy_; };
  mu_.Await(absl::Condition(&idle));
}

void PeriodicEvaluator::Loop() {
  while (true) {
    Snapshot snapshot;
    {
      absl::MutexLock lock(&mu_);
      auto work = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return stop_ || waiting_; };
      mu_.Await(absl::Condition(&work));
      if (stop_) return;
      snapshot = *std::move(waiting_);
      waiting_.reset();
      busy_ = true;
    }
    // The snapshot came from the same config's network, so it always fits.
    if (auto s = ImportWeights(snapshot.weights, net_); !s.ok()) {
      spdlog::error("evaluation: {}", std::string(s.message()));
    } else {
      EvaluationOptions options;
      options.num_games = config_.learner().eval_games();
      options.seed = static_cast<uint32_t>(config_.learner().eval_seed());
      options.max_steps = config_.learner().eval_max_steps();
      options.cancel = &cancel_;
      const absl::Time started = absl::Now();
      auto result = EvaluateGreedy(config_.game(), {net_}, options);
      if (result.ok()) {
        hanabi_sad::Evaluation e;
        e.set_mean_score(result->mean_score);
        e.set_sem(result->sem);
        e.set_perfect_rate(result->perfect_rate);
        e.set_games(result->games);
        e.set_at_update(snapshot.update);
        e.set_at_uptime_s(absl::ToDoubleSeconds(absl::Now() - start_));
        for (int n : result->histogram) e.add_score_histogram(n);
        spdlog::info(
            "evaluation at update {}: mean score {:.2f} +/- {:.2f}, perfect {:.1f}%, "
            "{} games in {:.1f} s",
            snapshot.update, e.mean_score(), e.sem(), 100 * e.perfect_rate(), e.games(),
            absl::ToDoubleSeconds(absl::Now() - started));
        done_(e);
      } else if (result.status().code() != absl::StatusCode::kCancelled) {
        spdlog::error("evaluation at update {}: {}", snapshot.update,
                      std::string(result.status().message()));
      }
    }
    absl::MutexLock lock(&mu_);
    busy_ = false;
  }
}

}  // namespace hanabi::learner
