#include "actor/actor.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <memory>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "actor/episode_sender.h"
#include "actor/inference_batcher.h"
#include "common/base/status_macros.h"
#include "common/base/tokens.h"
#include "common/model/game_group.h"
#include "common/model/model_weights.h"
#include "common/model/net_options.h"
#include "common/model/torch_error.h"
#include "common/rpc/grpc_support.h"
#include "common/wire/episode_validator.h"
#include "common/wire/insert_stream_owner.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "proto/learner_service.grpc.pb.h"
#include "proto/replay_service.grpc.pb.h"
#include "spdlog/fmt/fmt.h"
#include "spdlog/spdlog.h"

namespace hanabi::actor {
namespace {

absl::Status Refused(const std::string& what, const grpc::Status& status) {
  return absl::FailedPreconditionError(
      absl::StrCat(what, " refuses this actor: ", status.error_message()));
}

// Leases a slot from the learner (renewing `want` with `token` when set), waiting while every
// slot is leased or the learner is unreachable; a renewal does not wait (UNAVAILABLE: retry
// later), and its call's deadline is `renewal_deadline`. `sent_at` receives when the granting
// call was sent. CANCELLED when stopped; FAILED_PRECONDITION when refused.
absl::StatusOr<hanabi_sad::RegisterActorResponse> LeaseSlotFrom(
    hanabi_sad::LearnerService::Stub& learner, const std::string& actor_id, std::optional<int> want,
    const std::string& token, absl::Duration renewal_deadline, const std::atomic<bool>& stop,
    absl::Time* sent_at) {
  hanabi_sad::RegisterActorRequest request;
  request.set_actor_id(actor_id);
  if (want) {
    request.set_want_index(*want);
    request.set_lease_token(token);
  }
  absl::Time next_note = absl::Now();
  while (!stop) {
    grpc::ClientContext context;
    context.set_deadline(
        absl::ToChronoTime(absl::Now() + (want ? renewal_deadline : absl::Seconds(5))));
    hanabi_sad::RegisterActorResponse response;
    // Before the learner's grant, so the lease as the actor counts it never outlasts the
    // learner's.
    *sent_at = absl::Now();
    const grpc::Status status = learner.RegisterActor(&context, request, &response);
    if (status.ok()) return response;
    if (status.error_code() == grpc::StatusCode::FAILED_PRECONDITION ||
        status.error_code() == grpc::StatusCode::INVALID_ARGUMENT || IsPermanentRefusal(status)) {
      return Refused("the learner", status);
    }
    if (want) return absl::UnavailableError(status.error_message());
    if (absl::Now() >= next_note) {
      spdlog::info("waiting for an actor slot from the learner ({})", status.error_message());
      next_note = absl::Now() + absl::Seconds(10);
    }
    absl::SleepFor(absl::Seconds(1));
  }
  return absl::CancelledError("stopped");
}

// Whether a failed weights request can never succeed as it is: the learner refuses the
// actor's token, or calls the request itself bad. Anything else (the learner away or
// restarting, a transient INTERNAL or RESOURCE_EXHAUSTED, a chunk stream cut short) is tried
// again.
bool IsPermanentWeightsFailure(const absl::Status& status) {
  return absl::IsUnauthenticated(status) || absl::IsPermissionDenied(status) ||
         absl::IsInvalidArgument(status);
}

std::string DefaultActorId() {
  char host[256] = "actor";
  gethostname(host, sizeof(host) - 1);
  // Readable in the learner's status; what keeps a restarted process's episodes new is the
  // incarnation every episode carries.
  return absl::StrCat(host, ":", getpid(), ":", absl::ToUnixSeconds(absl::Now()));
}

int64_t Nanos(absl::Time since) { return absl::ToInt64Nanoseconds(absl::Now() - since); }

// splitmix64 of `seed` and `incarnation`: seeds of one slot differ between processes.
uint64_t MixSeed(uint64_t seed, uint64_t incarnation) {
  uint64_t z = seed ^ (incarnation * 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

}  // namespace

absl::Status ActorOptions::Validate() const {
  if (learner_address.empty()) return absl::InvalidArgumentError("--learner must be HOST:PORT");
  if (replay_address.empty()) return absl::InvalidArgumentError("--replay must be HOST:PORT");
  if (num_actors < 1) return absl::InvalidArgumentError("--num_actors must be at least 1");
  if (actor_index < -1 || actor_index >= num_actors) {
    return absl::InvalidArgumentError(absl::StrCat("--actor_index is ", actor_index,
                                                   "; it must be in [0, --num_actors) or lease"));
  }
  // Each thread's episodes carry the id with "/tN" appended, within the replay's bound.
  if (actor_id.size() + 8 > kMaxActorIdBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("--actor_id has ", actor_id.size(), " bytes; at most ", kMaxActorIdBytes - 8));
  }
  return absl::OkStatus();
}

absl::StatusOr<hanabi_sad::RunConfig> FetchRunConfig(const ActorOptions& options,
                                                     const std::atomic<bool>& stop) {
  RETURN_IF_ERROR(options.Validate());
  std::shared_ptr<grpc::Channel> channel = options.learner_channel;
  if (channel == nullptr) {
    ASSIGN_OR_RETURN(channel, OpenChannel(options.learner_address, options.security, Role::kActor,
                                          64 << 20));
  }
  auto stub = hanabi_sad::LearnerService::NewStub(channel);
  hanabi_sad::GetConfigResponse response;
  // A plain client cannot tell a TLS server from a dead one; the waiting line says so.
  const std::string tls_hint =
      options.security.enabled() || IsLoopbackAddress(options.learner_address)
          ? ""
          : "; if it serves TLS, this actor needs --secrets";
  const std::string learner = absl::StrCat("the learner at ", options.learner_address);
  const grpc::Status status = WaitForService(learner + tls_hint, stop, [&](grpc::ClientContext& c) {
    return stub->GetConfig(&c, {}, &response);
  });
  if (IsPermanentRefusal(status)) return Refused(learner, status);
  if (!status.ok()) return absl::CancelledError("stopped while waiting for the learner");
  hanabi_sad::RunConfig config = response.config();
  hanabi_sad::ActorConfig& actor = *config.mutable_actor();
  if (options.threads >= 0) actor.set_threads(options.threads);
  if (options.games_per_thread >= 0) actor.set_games_per_thread(options.games_per_thread);
  if (!options.device.empty()) actor.set_device(options.device);
  if (actor.threads() == 0) {
    actor.set_threads(static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  }
  RETURN_IF_ERROR(ValidateRunConfig(config));
  return config;
}

Actor::Actor(const ActorOptions& options, const hanabi_sad::RunConfig& config, R2d2Net net,
             torch::Device device)
    : options_(options),
      config_(config),
      actor_id_(options.actor_id.empty() ? DefaultActorId() : options.actor_id),
      incarnation_(RandomIncarnation()),
      net_(std::move(net)),
      device_(device) {}

absl::StatusOr<std::unique_ptr<Actor>> Actor::Create(const ActorOptions& options,
                                                     const hanabi_sad::RunConfig& config,
                                                     const std::atomic<bool>& stop) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(auto net_options, NetOptionsFor(config));
  ASSIGN_OR_RETURN(auto device, DeviceFor(config.actor().device(), "actor.device"));
  ASSIGN_OR_RETURN(auto net, CreateR2d2Net(net_options));
  std::unique_ptr<Actor> actor(new Actor(options, config, std::move(net), device));
  RETURN_IF_ERROR(actor->Connect(stop));
  RETURN_IF_ERROR(actor->LeaseSlot(stop));
  RETURN_IF_ERROR(actor->TakeFirstWeights(stop));
  RETURN_IF_ERROR(actor->CreateGames());
  return actor;
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> Actor::ChannelTo(
    const std::string& address, std::shared_ptr<grpc::Channel> given) const {
  if (given != nullptr) return given;
  return OpenChannel(address, options_.security, Role::kActor,
                     config_.replay().max_message_bytes());
}

absl::Status Actor::Connect(const std::atomic<bool>& stop) {
  // The replay server must serve the learner's game.
  ASSIGN_OR_RETURN(replay_channel_, ChannelTo(options_.replay_address, options_.replay_channel));
  replay_ = hanabi_sad::ReplayService::NewStub(replay_channel_);
  hanabi_sad::GetConfigResponse replay_config;
  const std::string replay_name = absl::StrCat("the replay server at ", options_.replay_address);
  const grpc::Status replay_status = WaitForService(replay_name, stop, [&](grpc::ClientContext& c) {
    return replay_->GetConfig(&c, {}, &replay_config);
  });
  if (IsPermanentRefusal(replay_status)) return Refused(replay_name, replay_status);
  if (!replay_status.ok()) return absl::CancelledError("stopped while waiting for the replay");
  if (!SameGame(replay_config.config().game(), config_.game())) {
    return absl::FailedPreconditionError(
        absl::StrCat("the replay server at ", options_.replay_address, " serves another game (",
                     GameIdentity(replay_config.config().game()), ") than the learner at ",
                     options_.learner_address, " (", GameIdentity(config_.game()), ")"));
  }
  ASSIGN_OR_RETURN(auto learner_channel,
                   ChannelTo(options_.learner_address, options_.learner_channel));
  learner_ = hanabi_sad::LearnerService::NewStub(learner_channel);
  const std::string& log = config_.actor().acknowledged_log();
  if (!log.empty()) {
    acknowledged_log_ = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (acknowledged_log_ < 0) {
      return absl::FailedPreconditionError(
          absl::StrCat("actor.acknowledged_log: cannot open ", log, ": ", strerror(errno)));
    }
  }
  return absl::OkStatus();
}

absl::Status Actor::LeaseSlot(const std::atomic<bool>& stop) {
  slot_ = {options_.actor_index, options_.num_actors, absl::InfiniteDuration(), ""};
  if (options_.actor_index >= 0) return absl::OkStatus();  // given by hand
  absl::Time sent;
  ASSIGN_OR_RETURN(auto leased, LeaseSlotFrom(*learner_, actor_id_, std::nullopt, "",
                                              absl::ZeroDuration(), stop, &sent));
  slot_ = {leased.actor_index(), leased.num_actors(), absl::Seconds(leased.lease_s()),
           leased.lease_token()};
  {
    absl::MutexLock lock(&lease_mu_);
    lease_ends_ = sent + slot_.lease;
  }
  spdlog::info("leased actor slot {} of {} from the learner (renewed every {})", slot_.index,
               slot_.of, absl::FormatDuration(slot_.lease / 4));
  return absl::OkStatus();
}

absl::Status Actor::TakeFirstWeights(const std::atomic<bool>& stop) {
  // The learner publishes when it starts.
  weights_request_.set_actor_id(actor_id_);
  weights_request_.set_have_version(-1);
  // Validated with the config (ValidateRunConfig).
  weights_request_.set_encoding(*WeightsEncodingOf(config_.actor().weights_encoding()));
  while (!stop) {
    auto pulled = PullWeights(*learner_, weights_request_);
    if (!pulled.ok()) {
      if (IsPermanentWeightsFailure(pulled.status())) return RefusedWeights(pulled.status());
      spdlog::info("waiting for weights from the learner ({})",
                   std::string(pulled.status().message()));
      absl::SleepFor(absl::Seconds(1));
    } else if (!pulled->has_value()) {  // nothing published yet
      absl::SleepFor(absl::Milliseconds(200));
    } else {
      RETURN_IF_ERROR(ImportWeights((*pulled)->tensors, net_));
      first_version_ = (*pulled)->version;
      first_updates_ = (*pulled)->updates;
      learner_incarnation_ = (*pulled)->incarnation;
      return absl::OkStatus();
    }
  }
  return absl::CancelledError("stopped while waiting for weights");
}

absl::Status Actor::CreateGames() {
  const hanabi_sad::ActorConfig& ac = config_.actor();
  const int threads = ac.threads() > 0 ? ac.threads() : 1;
  const int games = ac.games_per_thread();
  // This process's games are a contiguous block of the run's list of exploration slots; deals
  // and exploration draws follow from the seed and the slot, so a run is repeatable.
  const int all_slots = slot_.of * threads * games;
  const uint32_t seed = static_cast<uint32_t>(ac.seed());
  first_game_slot_ = slot_.index * threads * games;
  for (int t = 0; t < threads; ++t) {
    GameGroupOptions group_options;
    group_options.record = true;
    group_options.seat_sequences = config_.learner().method() == hanabi_sad::LearnerConfig::IQL;
    group_options.n_step = config_.learner().n_step();
    group_options.gamma = config_.learner().gamma();
    group_options.epsilon_anneal_updates = ac.epsilon_anneal_updates();
    group_options.learner_updates = first_updates_;
    group_options.actor_id = absl::StrCat(actor_id_, "/t", t);
    // The incarnation is mixed in: a process started again on the same slot (after a crash,
    // or the previous holder's lease lost) deals and explores games of its own instead of
    // replaying its predecessor's.
    group_options.exploration_seed =
        MixSeed(static_cast<uint64_t>(seed) * 1000003u +
                    static_cast<uint64_t>(first_game_slot_ + t * games),
                incarnation_);
    std::vector<std::unique_ptr<Environment>> envs;
    for (int g = 0; g < games; ++g) {
      const int slot = first_game_slot_ + t * games + g;
      group_options.epsilons.push_back(
          ApeXEpsilon(slot, all_slots, ac.base_epsilon(), ac.epsilon_alpha()));
      ASSIGN_OR_RETURN(auto env,
                       CreateTrainingEnvironment(
                           config_.game(), static_cast<uint32_t>(MixSeed(
                                               seed * 7919u + static_cast<uint32_t>(slot),
                                               incarnation_))));
      envs.push_back(std::move(env));
    }
    groups_.push_back(std::make_unique<GameGroup>(std::move(envs), std::move(group_options)));
  }
  return absl::OkStatus();
}

Actor::~Actor() {
  Shutdown();
  if (acknowledged_log_ >= 0) ::close(acknowledged_log_);
}

void Actor::Fail(absl::Status status) {
  absl::MutexLock lock(&mu_);
  if (error_.ok()) error_ = std::move(status);
  failed_ = true;
}

void Actor::Start() {
  InferenceBatcherOptions batcher_options;
  batcher_options.clients = static_cast<int>(groups_.size());
  batcher_options.weights_version = first_version_;
  batcher_options.before_pass = options_.before_pass;
  batcher_ = std::make_unique<InferenceBatcher>(net_, device_, batcher_options);
  learner_version_ = fetched_version_ = first_version_;
  learner_updates_ = first_updates_;

  EpisodeSenderOptions sender_options;
  sender_options.channel = replay_channel_;
  sender_options.replay_address = options_.replay_address;
  sender_options.owner = InsertStreamOwner(actor_id_, incarnation_);
  sender_options.queue_episodes = config_.actor().send_queue_episodes();
  sender_options.max_message_bytes = config_.replay().max_message_bytes();
  sender_options.acknowledged_log_fd = acknowledged_log_;
  sender_ = std::make_unique<EpisodeSender>(sender_options);

  started_ = true;
  weights_thread_ = std::thread([this] { FollowWeights(); });
  if (slot_.lease != absl::InfiniteDuration()) {
    lease_thread_ = std::thread([this] { KeepLease(); });
  }
  for (const auto& group : groups_) {
    workers_.emplace_back([this, g = group.get()] { Act(*g); });
  }
}

absl::Status Actor::Run(const std::atomic<bool>& stop) {
  Start();
  const int games = config_.actor().games_per_thread();
  const int here = static_cast<int>(groups_.size()) * games;
  spdlog::info(
      "actor {} (incarnation {:x}): {} threads x {} games of {} (exploration slots {}..{} of "
      "{}), learner {}, replay {}",
      actor_id_, incarnation_, groups_.size(), games, config_.game().ShortDebugString(),
      first_game_slot_, first_game_slot_ + here - 1, slot_.of * here, options_.learner_address,
      options_.replay_address);
  const absl::Duration log_every = absl::Seconds(config_.actor().log_interval_s());
  Snapshot last = TakeSnapshot();
  while (!stop && !failed_) {
    absl::SleepFor(absl::Milliseconds(200));
    if (absl::Status refused = sender_->failure(); !refused.ok()) {
      Fail(std::move(refused));
      break;
    }
    if (absl::Now() - last.at < log_every) continue;
    const Snapshot now = TakeSnapshot();
    LogProgress(last, now);
    last = now;
  }
  Shutdown();
  absl::MutexLock lock(&mu_);
  return error_;
}

void Actor::Shutdown() {
  if (!started_ || shut_down_) return;
  shut_down_ = true;
  // Stop acting, send what is queued (bounded), join everything.
  acting_stop_ = true;
  batcher_->Close();
  const int64_t unsent = sender_->Stop(options_.flush_deadline);
  for (std::thread& w : workers_) w.join();
  {
    absl::MutexLock lock(&mu_);
    stop_background_.Notify();
    if (weights_context_ != nullptr) weights_context_->TryCancel();
  }
  weights_thread_.join();
  if (lease_thread_.joinable()) lease_thread_.join();
  spdlog::info("actor stopped: {} episodes acknowledged, {} unsent", sender_->stats().acknowledged,
               unsent);
}

void Actor::Act(GameGroup& group) {
  absl::Status status;
  try {
    status = ActUntilStopped(group);
  } catch (const std::exception& e) {
    status = TorchError("acting", e);
  }
  if (!status.ok()) Fail(std::move(status));
}

absl::Status Actor::ActUntilStopped(GameGroup& group) {
  const int rows = group.rows();
  const int players = group.num_players();
  torch::Tensor obs = torch::empty({rows, group.observation_size()});
  torch::Tensor legal = torch::empty({rows, group.num_actions()});
  R2d2Hidden hidden = batcher_->InitialHidden(rows);
  std::vector<FinishedGame> finished;
  while (!acting_stop_) {
    if (!WaitForLease()) return absl::OkStatus();  // stopping
    absl::Time t0 = absl::Now();
    group.WriteInputs(absl::MakeSpan(obs.data_ptr<float>(), obs.numel()),
                      absl::MakeSpan(legal.data_ptr<float>(), legal.numel()));
    counters_.engine_ns += Nanos(t0);
    t0 = absl::Now();
    auto reply = batcher_->Infer({obs, legal, hidden});
    counters_.inference_ns += Nanos(t0);
    if (absl::IsCancelled(reply.status())) return absl::OkStatus();  // shutting down
    if (!reply.ok()) return reply.status();
    hidden = reply->hidden;
    t0 = absl::Now();
    finished.clear();
    group.SetLearnerUpdates(learner_updates_);
    group.Act(absl::MakeConstSpan(reply->q.data_ptr<float>(), reply->q.numel()),
              reply->weights_version, &finished);
    counters_.steps += group.num_games();
    counters_.engine_ns += Nanos(t0);
    t0 = absl::Now();
    for (FinishedGame& f : finished) {
      hidden.h.narrow(1, f.game * players, players).zero_();
      hidden.c.narrow(1, f.game * players, players).zero_();
      counters_.episodes += 1;
      counters_.score_sum += f.score;
      for (hanabi_sad::Episode& e : f.episodes) {
        e.set_incarnation(incarnation_);
        if (!sender_->Send(std::move(e))) return absl::OkStatus();  // the sender stopped
      }
    }
    counters_.sending_ns += Nanos(t0);
  }
  return absl::OkStatus();
}

void Actor::FollowWeights() {
  const absl::Duration poll = absl::Seconds(config_.actor().weights_poll_s());
  last_poll_ = absl::Now();
  while (!stop_background_.WaitForNotificationWithTimeout(poll)) PullNewerWeights();
}

void Actor::KeepLease() {
  // Every lease_s / 4, on this thread alone, so a slow weights pull never delays a renewal; a
  // renewal the learner did not answer is tried again each second. The lease is a fence: once
  // it would end unrenewed (counted from when the granting call was sent, so never after the
  // learner's), acting and sending stop until a renewal succeeds, so that two actors never act
  // on one exploration slot at once; a slot given to another actor meanwhile ends this one.
  const absl::Duration every = slot_.lease / 4;
  const absl::Duration retry = std::min(absl::Seconds(1), every);
  absl::Time next = absl::Now() + every;
  bool warned = false;
  auto wake = [&] {
    absl::MutexLock lock(&lease_mu_);
    return lease_held_ ? std::min(next, lease_ends_) : next;
  };
  while (!stop_background_.WaitForNotificationWithDeadline(wake())) {
    const absl::Time now = absl::Now();
    if (now >= LeaseEnds()) HoldLease(false);
    if (now < next) continue;
    const std::atomic<bool> never{false};  // a renewal makes one call, it does not wait
    // The call's own deadline ends no later than the lease (but gives it 100 ms at least).
    const absl::Duration deadline = std::max(
        absl::Milliseconds(100), std::min({absl::Seconds(5), every, LeaseEnds() - now}));
    absl::Time sent;
    auto result = LeaseSlotFrom(*learner_, actor_id_, slot_.index, slot_.token, deadline, never,
                                &sent);
    if (result.ok()) {
      if (warned) spdlog::info("renewed the lease on actor slot {} again", slot_.index);
      warned = false;
      {
        absl::MutexLock lock(&lease_mu_);
        lease_ends_ = sent + slot_.lease;
      }
      HoldLease(true);
      next = sent + every;
      continue;
    }
    if (!absl::IsUnavailable(result.status())) {  // another actor holds the slot now
      Fail(result.status());
      return;
    }
    if (!warned) {
      spdlog::warn("cannot renew the lease on actor slot {} ({}); retrying (it ends at {})",
                   slot_.index, std::string(result.status().message()),
                   absl::FormatTime("%T", LeaseEnds(), absl::LocalTimeZone()));
      warned = true;
    }
    next = absl::Now() + retry;
  }
}

absl::Time Actor::LeaseEnds() const {
  absl::MutexLock lock(&lease_mu_);
  return lease_ends_;
}

void Actor::HoldLease(bool held) {
  {
    absl::MutexLock lock(&lease_mu_);
    if (lease_held_ == held) return;
    lease_held_ = held;
  }
  sender_->SetPaused(!held);
  if (held) {
    spdlog::info("acting and sending again: the lease on actor slot {} is renewed", slot_.index);
  } else {
    spdlog::warn(
        "stopped acting and sending: the lease on actor slot {} ended without a renewal (the "
        "learner may give the slot to another actor); waiting for a renewal",
        slot_.index);
  }
}

bool Actor::WaitForLease() {
  absl::MutexLock lock(&lease_mu_);
  while (!lease_held_) {
    if (acting_stop_) return false;
    lease_mu_.AwaitWithTimeout(absl::Condition(&lease_held_), absl::Milliseconds(100));
  }
  return !acting_stop_;
}

void Actor::PullNewerWeights() {
  // The steps since the previous poll go with the request (the learner's status).
  const absl::Time now = absl::Now();
  const int64_t steps = counters_.steps;
  weights_request_.set_have_version(fetched_version_);
  weights_request_.set_have_incarnation(learner_incarnation_);
  weights_request_.set_steps_per_s(static_cast<double>(steps - last_poll_steps_) /
                                   std::max(1e-3, absl::ToDoubleSeconds(now - last_poll_)));
  last_poll_ = now;
  last_poll_steps_ = steps;
  // A failed pull or import is tried again at once, a few times, so that a transient failure
  // costs milliseconds rather than a publish interval; then at the next poll.
  absl::Status failure;
  for (int attempt = 0; attempt < kWeightsAttempts; ++attempt) {
    if (attempt > 0 && stop_background_.WaitForNotificationWithTimeout(kWeightsRetry)) return;
    failure = PullWeightsOnce();
    if (failure.ok()) {
      next_warning_ = absl::InfinitePast();
      return;
    }
  }
  if (absl::Now() >= next_warning_) {  // acting goes on with the weights it has
    spdlog::warn("no new weights from the learner at {} ({} tries): {}", options_.learner_address,
                 kWeightsAttempts, std::string(failure.message()));
    next_warning_ = absl::Now() + absl::Seconds(30);
  }
}

absl::Status Actor::PullWeightsOnce() {
  // Cancellable by Shutdown, which must not wait out the deadline of a pull from a learner
  // that vanished.
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  {
    absl::MutexLock lock(&mu_);
    if (stop_background_.HasBeenNotified()) return absl::OkStatus();
    weights_context_ = &context;
  }
  // The learner's newest version comes with every answer (its trailing metadata), so no other
  // call is needed to know how far behind the actor is.
  int64_t newest = -1;
  auto pulled = PullWeights(*learner_, weights_request_, &context, &newest);
  {
    absl::MutexLock lock(&mu_);
    weights_context_ = nullptr;
  }
  if (newest >= 0) learner_version_ = newest;
  if (!pulled.ok()) {
    if (!IsPermanentWeightsFailure(pulled.status())) return pulled.status();
    Fail(RefusedWeights(pulled.status()));
    return absl::OkStatus();
  }
  if (!pulled->has_value()) return absl::OkStatus();  // nothing newer
  const int64_t version = (*pulled)->version, updates = (*pulled)->updates;
  const uint64_t from = (*pulled)->incarnation;
  RETURN_IF_ERROR(batcher_->SetWeights(**std::move(pulled)));
  if (from != learner_incarnation_) {
    spdlog::info("weights v{} from a restarted learner (incarnation {:x})", version, from);
  }
  fetched_version_ = version;
  learner_updates_ = updates;
  learner_incarnation_ = from;
  return absl::OkStatus();
}

absl::Status Actor::RefusedWeights(const absl::Status& status) const {
  return absl::FailedPreconditionError(
      absl::StrCat("weights from the learner at ", options_.learner_address,
                   " (retrying cannot mend it): ", status.message()));
}

Actor::Snapshot Actor::TakeSnapshot() const {
  return {absl::Now(),         counters_.steps,        counters_.episodes,   counters_.score_sum,
          counters_.engine_ns, counters_.inference_ns, counters_.sending_ns, batcher_->stats()};
}

void Actor::LogProgress(const Snapshot& last, const Snapshot& now) const {
  const double dt = absl::ToDoubleSeconds(now.at - last.at);
  const double engine = static_cast<double>(now.engine_ns - last.engine_ns);
  const double inference = static_cast<double>(now.inference_ns - last.inference_ns);
  const double sending = static_cast<double>(now.sending_ns - last.sending_ns);
  const double busy = engine + inference + sending;
  const int64_t passes = now.batch.passes - last.batch.passes;
  const int64_t episodes = now.episodes - last.episodes;
  const EpisodeSender::Stats sent = sender_->stats();
  // The replay's ratio and its rate limiter's waits (an insert held back pauses acting).
  std::string replay_line;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
  hanabi_sad::GetStatsResponse stats;
  if (replay_->GetStats(&context, {}, &stats).ok()) {
    replay_line = fmt::format(
        ", replay {:.2f} samples/insert, limiter waits: inserts {:.1f} s samples {:.1f} s",
        stats.stats().samples_per_insert(), stats.stats().insert_wait_s(),
        stats.stats().sample_wait_s());
  }
  const int64_t version = batcher_->weights_version();
  spdlog::info(
      "actor: {:.0f} steps/s, {:.1f} episodes/s, mean score {:.2f}, forward batch {:.0f}, "
      "weights v{} ({} updates behind), time: engine {:.0f}% inference {:.0f}% sending {:.0f}%, "
      "queued {} acknowledged {}{}{}",
      (now.steps - last.steps) / dt, episodes / dt,
      episodes > 0 ? static_cast<double>(now.score_sum - last.score_sum) / episodes : 0.0,
      passes > 0 ? static_cast<double>(now.batch.rows - last.batch.rows) / passes : 0.0, version,
      std::max<int64_t>(0, learner_version_ - version), busy > 0 ? 100 * engine / busy : 0.0,
      busy > 0 ? 100 * inference / busy : 0.0, busy > 0 ? 100 * sending / busy : 0.0, sent.queued,
      sent.acknowledged, replay_line, sent.connected ? "" : " (replay server unreachable)");
}

absl::Status RunActor(const ActorOptions& options, const hanabi_sad::RunConfig& config,
                      const std::atomic<bool>& stop) {
  auto actor = Actor::Create(options, config, stop);
  if (absl::IsCancelled(actor.status())) return absl::OkStatus();  // stopped while waiting
  if (!actor.ok()) return actor.status();
  return (*actor)->Run(stop);
}

}  // namespace hanabi::actor
