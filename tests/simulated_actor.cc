#include "tests/simulated_actor.h"

#include <algorithm>
#include <random>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/base/tokens.h"
#include "common/model/model_weights.h"
#include "common/wire/insert_stream_owner.h"
#include "common/wire/run_config.h"

namespace hanabi::test_support {

SimulatedActor::SimulatedActor(const SimulatedActorOptions& options)
    : options_(options),
      period_(absl::Seconds(1 / options.episodes_per_s)),
      incarnation_(RandomIncarnation()),
      learner_(hanabi_sad::LearnerService::NewStub(options.learner)),
      replay_(hanabi_sad::ReplayService::NewStub(options.replay)) {
  actor::EpisodeSenderOptions sender;
  sender.channel = options.replay;
  sender.replay_address = options.replay_address;
  sender.owner = InsertStreamOwner(name(), incarnation_);
  sender.queue_episodes = options.config->actor().send_queue_episodes();
  sender.max_message_bytes = options.config->replay().max_message_bytes();
  sender_ = std::make_unique<actor::EpisodeSender>(sender);
}

SimulatedActor::~SimulatedActor() {
  if (thread_.joinable()) thread_.join();
}

std::string SimulatedActor::name() const { return absl::StrCat("swarm-", options_.id); }

void SimulatedActor::Start(const std::atomic<bool>& stop) {
  thread_ = std::thread([this, &stop] { Run(stop); });
}

void SimulatedActor::Join() {
  thread_.join();
  stats_ = sender_->stats();
  latencies_ = sender_->AckLatenciesMs();
  sender_->Stop(absl::ZeroDuration());  // a bench: what is still queued need not arrive
}

bool SimulatedActor::Lease() {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  hanabi_sad::RegisterActorRequest request;
  request.set_actor_id(name());
  if (!token_.empty()) {
    request.set_want_index(slot_);
    request.set_lease_token(token_);
  }
  hanabi_sad::RegisterActorResponse response;
  ++options_.counters->lease_calls;
  if (!learner_->RegisterActor(&context, request, &response).ok()) {
    ++options_.counters->lease_errors;
    return false;
  }
  slot_ = response.actor_index();
  token_ = response.lease_token();
  leased_ = true;
  return true;
}

void SimulatedActor::PollWeights() {
  hanabi_sad::GetWeightsRequest request;
  request.set_actor_id(name());
  request.set_have_version(version_);
  request.set_have_incarnation(learner_incarnation_);
  request.set_encoding(*WeightsEncodingOf(options_.config->actor().weights_encoding()));
  int64_t newest = -1;  // as the actor learns it: from the answer itself
  auto pulled = PullWeights(*learner_, request, nullptr, &newest);
  if (!pulled.ok()) {
    ++options_.counters->weights_errors;
    return;
  }
  if (!pulled->has_value()) return;
  int64_t bytes = 0;
  for (const auto& t : (*pulled)->tensors) bytes += static_cast<int64_t>(t.ByteSizeLong());
  ++options_.counters->weights_pulls;
  options_.counters->weights_bytes += bytes;
  version_ = (*pulled)->version;
  learner_incarnation_ = (*pulled)->incarnation;
}

void SimulatedActor::ReplayStats() {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
  hanabi_sad::GetStatsResponse stats;
  if (!replay_->GetStats(&context, {}, &stats).ok()) ++options_.counters->config_errors;
}

void SimulatedActor::Run(const std::atomic<bool>& stop) {
  const hanabi_sad::RunConfig& config = *options_.config;
  // What an actor does once at start: the run config from the learner, the replay's to check
  // it serves the same game.
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    hanabi_sad::GetConfigResponse response;
    if (!learner_->GetConfig(&context, {}, &response).ok()) ++options_.counters->config_errors;
  }
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    hanabi_sad::GetConfigResponse response;
    if (!replay_->GetConfig(&context, {}, &response).ok()) ++options_.counters->config_errors;
  }
  const absl::Duration renew = absl::Seconds(config.actor().lease_s() / 4);
  const absl::Duration poll = absl::Seconds(config.actor().weights_poll_s());
  const absl::Duration log = absl::Seconds(config.actor().log_interval_s());
  std::mt19937_64 rng(options_.id);
  // Spread the actors' schedules over one period, as independent processes would be.
  auto spread = [&](absl::Duration d) { return d * std::uniform_real_distribution<>(0, 1)(rng); };
  absl::Time next_episode = absl::Now() + spread(period_);
  absl::Time next_poll = absl::Now() + spread(poll);
  absl::Time next_log = absl::Now() + log;
  absl::Time next_renewal = absl::Now();
  uint64_t sequence = 0;
  const std::vector<hanabi_sad::Episode>& episodes = *options_.episodes;
  while (!stop) {
    const absl::Time now = absl::Now();
    if (now >= next_renewal) next_renewal = now + (Lease() ? renew : absl::Seconds(1));
    if (now >= next_poll) {
      PollWeights();
      next_poll += poll;
    }
    if (now >= next_log) {
      ReplayStats();
      next_log += log;
    }
    if (now >= next_episode) {
      hanabi_sad::Episode e = episodes[sequence % episodes.size()];
      e.set_actor_id(name());
      e.set_incarnation(incarnation_);
      e.set_sequence(sequence++);
      e.set_weights_version(std::max<int64_t>(version_, 0));
      if (!sender_->Send(std::move(e))) {
        ++options_.counters->send_errors;
        return;
      }
      next_episode += period_;
    }
    const absl::Time wake = std::min({next_episode, next_poll, next_renewal, next_log});
    absl::SleepFor(std::min(wake - absl::Now(), absl::Milliseconds(100)));
  }
}

}  // namespace hanabi::test_support
