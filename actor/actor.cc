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

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "actor/episode_sender.h"
#include "actor/inference_batcher.h"
#include "common/game_group.h"
#include "common/model_weights.h"
#include "common/net_options.h"
#include "common/run_config.h"
#include "grpcpp/grpcpp.h"
#include "proto/learner_service.grpc.pb.h"
#include "proto/replay_service.grpc.pb.h"
#include "spdlog/fmt/fmt.h"
#include "spdlog/spdlog.h"

namespace hanabi::actor {
namespace {

// Calls `get` until it succeeds or `stop`, logging every 10 s that it waits for `what`. A
// refused token ends the wait with that status: retrying cannot mend it.
template <typename Get>
grpc::Status WaitFor(const std::string& what, const std::atomic<bool>& stop, Get get) {
  absl::Time next_note = absl::Now();
  while (!stop) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    const grpc::Status status = get(context);
    if (status.ok() || IsPermanentRefusal(status)) return status;
    if (absl::Now() >= next_note) {
      spdlog::info("waiting for {} ({})", what, status.error_message());
      next_note = absl::Now() + absl::Seconds(10);
    }
    absl::SleepFor(absl::Milliseconds(500));
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "stopped");
}

absl::Status Refused(const std::string& what, const grpc::Status& status) {
  return absl::FailedPreconditionError(
      absl::StrCat(what, " refuses this actor: ", status.error_message()));
}

// A leased exploration slot.
struct Slot {
  int index = 0;
  int of = 1;
  absl::Duration lease;
};

// Leases a slot from the learner (renewing `want` when set), waiting while every slot is leased
// or the learner is unreachable. CANCELLED when stopped; FAILED_PRECONDITION when refused.
absl::StatusOr<Slot> LeaseSlot(hanabi_sad::LearnerService::Stub& learner,
                               const std::string& actor_id, std::optional<int> want,
                               const std::atomic<bool>& stop) {
  hanabi_sad::RegisterActorRequest request;
  request.set_actor_id(actor_id);
  if (want) request.set_want_index(*want);
  absl::Time next_note = absl::Now();
  while (!stop) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    hanabi_sad::RegisterActorResponse response;
    const grpc::Status status = learner.RegisterActor(&context, request, &response);
    if (status.ok()) {
      return Slot{response.actor_index(), response.num_actors(), absl::Seconds(response.lease_s())};
    }
    if (status.error_code() == grpc::StatusCode::FAILED_PRECONDITION ||
        IsPermanentRefusal(status)) {
      return Refused("the learner", status);
    }
    if (want) return absl::UnavailableError(status.error_message());  // a renewal retries later
    if (absl::Now() >= next_note) {
      spdlog::info("waiting for an actor slot from the learner ({})", status.error_message());
      next_note = absl::Now() + absl::Seconds(10);
    }
    absl::SleepFor(absl::Seconds(1));
  }
  return absl::CancelledError("stopped");
}

std::string DefaultActorId() {
  char host[256] = "actor";
  gethostname(host, sizeof(host) - 1);
  // The start time keeps a restarted process's (actor_id, sequence) pairs new.
  return absl::StrCat(host, ":", getpid(), ":", absl::ToUnixSeconds(absl::Now()));
}

// What the acting threads count, read by the log line.
struct Counters {
  std::atomic<int64_t> steps{0};  // environment steps over all games
  std::atomic<int64_t> episodes{0};
  std::atomic<int64_t> score_sum{0};
  std::atomic<int64_t> engine_ns{0};
  std::atomic<int64_t> inference_ns{0};
  std::atomic<int64_t> sending_ns{0};
};

int64_t Nanos(absl::Time since) { return absl::ToInt64Nanoseconds(absl::Now() - since); }

}  // namespace

absl::Status ActorOptions::Validate() const {
  if (learner_address.empty()) return absl::InvalidArgumentError("--learner must be HOST:PORT");
  if (replay_address.empty()) return absl::InvalidArgumentError("--replay must be HOST:PORT");
  if (num_actors < 1) return absl::InvalidArgumentError("--num_actors must be at least 1");
  if (actor_index < -1 || actor_index >= num_actors) {
    return absl::InvalidArgumentError(absl::StrCat("--actor_index is ", actor_index,
                                                   "; it must be in [0, --num_actors) or lease"));
  }
  return absl::OkStatus();
}

absl::StatusOr<hanabi_sad::RunConfig> FetchRunConfig(const ActorOptions& options,
                                                     const std::atomic<bool>& stop) {
  if (auto s = options.Validate(); !s.ok()) return s;
  auto channel = OpenChannel(options.learner_address, options.security, Role::kActor, 64 << 20);
  if (!channel.ok()) return channel.status();
  auto stub = hanabi_sad::LearnerService::NewStub(*channel);
  hanabi_sad::GetConfigResponse response;
  // A plain client cannot tell a TLS server from a dead one; the waiting line says so.
  const std::string tls_hint =
      options.security.enabled() || IsLoopbackAddress(options.learner_address)
          ? ""
          : "; if it serves TLS, this actor needs --secrets";
  const std::string learner = absl::StrCat("the learner at ", options.learner_address);
  const grpc::Status status = WaitFor(learner + tls_hint, stop, [&](grpc::ClientContext& c) {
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
  if (auto s = ValidateRunConfig(config); !s.ok()) return s;
  return config;
}

absl::Status RunActor(const ActorOptions& options, const hanabi_sad::RunConfig& config,
                      const std::atomic<bool>& stop) {
  if (auto s = options.Validate(); !s.ok()) return s;
  const hanabi_sad::ActorConfig& ac = config.actor();
  const int max_message = config.replay().max_message_bytes();

  // The replay server must serve the learner's game.
  auto replay_channel =
      OpenChannel(options.replay_address, options.security, Role::kActor, max_message);
  if (!replay_channel.ok()) return replay_channel.status();
  auto replay = hanabi_sad::ReplayService::NewStub(*replay_channel);
  hanabi_sad::GetConfigResponse replay_config;
  const std::string replay_name = absl::StrCat("the replay server at ", options.replay_address);
  const grpc::Status replay_status = WaitFor(replay_name, stop, [&](grpc::ClientContext& c) {
    return replay->GetConfig(&c, {}, &replay_config);
  });
  if (IsPermanentRefusal(replay_status)) return Refused(replay_name, replay_status);
  if (!replay_status.ok()) return absl::OkStatus();  // stopped while waiting
  if (!SameGame(replay_config.config().game(), config.game())) {
    return absl::FailedPreconditionError(
        absl::StrCat("the replay server at ", options.replay_address, " serves another game (",
                     GameIdentity(replay_config.config().game()), ") than the learner at ",
                     options.learner_address, " (", GameIdentity(config.game()), ")"));
  }

  auto net_options = NetOptionsFor(config);
  if (!net_options.ok()) return net_options.status();
  auto device = DeviceFor(ac.device(), "actor.device");
  if (!device.ok()) return device.status();
  auto net = CreateR2d2Net(*net_options);
  if (!net.ok()) return net.status();
  const int threads = ac.threads() > 0 ? ac.threads() : 1;
  const int games = ac.games_per_thread();

  const std::string actor_id = options.actor_id.empty() ? DefaultActorId() : options.actor_id;
  auto learner_channel =
      OpenChannel(options.learner_address, options.security, Role::kActor, max_message);
  if (!learner_channel.ok()) return learner_channel.status();
  auto learner = hanabi_sad::LearnerService::NewStub(*learner_channel);
  auto sender_credentials = options.security.ChannelCredentials(Role::kActor);
  if (!sender_credentials.ok()) return sender_credentials.status();
  int acknowledged_log = -1;
  if (!ac.acknowledged_log().empty()) {
    acknowledged_log = ::open(ac.acknowledged_log().c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (acknowledged_log < 0) {
      return absl::FailedPreconditionError(absl::StrCat(
          "actor.acknowledged_log: cannot open ", ac.acknowledged_log(), ": ", strerror(errno)));
    }
  }
  absl::Cleanup close_acknowledged_log = [acknowledged_log] {
    if (acknowledged_log >= 0) ::close(acknowledged_log);
  };

  // The exploration slot: leased from the learner, or given by hand.
  Slot slot{options.actor_index, options.num_actors, absl::InfiniteDuration()};
  if (options.actor_index < 0) {
    auto leased = LeaseSlot(*learner, actor_id, std::nullopt, stop);
    if (absl::IsCancelled(leased.status())) return absl::OkStatus();
    if (!leased.ok()) return leased.status();
    slot = *leased;
    spdlog::info("leased actor slot {} of {} from the learner (renewed every {})", slot.index,
                 slot.of, absl::FormatDuration(slot.lease / 4));
  }

  // The first weights before acting: the learner publishes when it starts.
  int64_t first_version = -1, first_updates = 0;
  uint64_t first_incarnation = 0;
  hanabi_sad::GetWeightsRequest weights_request;
  weights_request.set_actor_id(actor_id);
  weights_request.set_have_version(-1);
  while (!stop && first_version < 0) {
    auto pulled = PullWeights(*learner, weights_request);
    if (!pulled.ok()) {
      if (absl::IsUnauthenticated(pulled.status())) {
        return absl::FailedPreconditionError(
            absl::StrCat("the learner at ", options.learner_address,
                         " refuses this actor: ", pulled.status().message()));
      }
      if (pulled.status().code() != absl::StatusCode::kUnavailable) return pulled.status();
      spdlog::info("waiting for weights from the learner ({})",
                   std::string(pulled.status().message()));
      absl::SleepFor(absl::Seconds(1));
      continue;
    }
    if (!pulled->has_value()) {  // nothing published yet
      absl::SleepFor(absl::Milliseconds(200));
      continue;
    }
    if (auto s = ImportWeights((*pulled)->tensors, *net); !s.ok()) return s;
    first_version = (*pulled)->version;
    first_updates = (*pulled)->updates;
    first_incarnation = (*pulled)->incarnation;
  }
  if (stop) return absl::OkStatus();
  InferenceBatcher batcher(*net, *device, threads, first_version);

  // Exploration slots: this process's games are a contiguous block of the run's list.
  const int slots_here = threads * games;
  const int all_slots = slot.of * slots_here;
  // Deals and exploration draws follow from the seed and the slot, so a run is repeatable.
  const uint32_t seed = static_cast<uint32_t>(ac.seed());
  const int first_slot = slot.index * slots_here;
  const bool seat_sequences = config.learner().method() == hanabi_sad::LearnerConfig::IQL;

  Counters counters;
  std::atomic<bool> acting_stop{false};
  std::vector<std::shared_ptr<GameGroup>> groups;
  for (int t = 0; t < threads; ++t) {
    GameGroupOptions group_options;
    group_options.record = true;
    group_options.seat_sequences = seat_sequences;
    group_options.n_step = config.learner().n_step();
    group_options.gamma = config.learner().gamma();
    group_options.epsilon_anneal_updates = ac.epsilon_anneal_updates();
    group_options.learner_updates = first_updates;
    group_options.actor_id = absl::StrCat(actor_id, "/t", t);
    group_options.exploration_seed =
        static_cast<uint64_t>(seed) * 1000003u + static_cast<uint64_t>(first_slot + t * games);
    std::vector<std::unique_ptr<Environment>> envs;
    for (int g = 0; g < games; ++g) {
      const int slot = first_slot + t * games + g;
      group_options.epsilons.push_back(
          ApeXEpsilon(slot, all_slots, ac.base_epsilon(), ac.epsilon_alpha()));
      auto env = CreateEnvironment(config.game(), seed * 7919u + static_cast<uint32_t>(slot));
      if (!env.ok()) return env.status();
      envs.push_back(*std::move(env));
    }
    groups.push_back(std::make_shared<GameGroup>(std::move(envs), std::move(group_options)));
  }
  // Weights: a background thread asks for newer ones and hands them to the batcher, and
  // renews the slot's lease.
  absl::Notification stop_weights;
  std::atomic<int64_t> learner_version{batcher.weights_version()};
  std::atomic<int64_t> fetched_version{batcher.weights_version()};
  // The learner's update count behind the newest weights (for the epsilon anneal).
  std::atomic<int64_t> learner_updates{first_updates};
  // Set when the lease could not be renewed because another actor holds the slot now.
  absl::Mutex lease_mu;
  absl::Status lease_lost;  // guarded by lease_mu
  std::atomic<bool> lost{false};
  std::thread weights_thread([&] {
    const absl::Duration poll = absl::Seconds(ac.weights_poll_s());
    absl::Time next_warning = absl::InfinitePast();
    absl::Time last_poll = absl::Now();
    absl::Time next_renewal = absl::Now() + slot.lease / 4;
    int64_t last_poll_steps = counters.steps;
    uint64_t incarnation = first_incarnation;
    while (!stop_weights.WaitForNotificationWithTimeout(poll)) {
      if (absl::Now() >= next_renewal) {
        auto renewed = LeaseSlot(*learner, actor_id, slot.index, stop);
        if (renewed.ok() || absl::IsUnavailable(renewed.status())) {
          // Unreachable: try again at the next poll; the learner keeps the slot for lease_s.
          next_renewal = renewed.ok() ? absl::Now() + slot.lease / 4 : absl::Now();
        } else if (!absl::IsCancelled(renewed.status())) {
          absl::MutexLock lock(&lease_mu);
          lease_lost = renewed.status();
          lost = true;
          return;
        }
      }
      // The steps since the previous poll go with the request (the learner's status).
      const absl::Time now = absl::Now();
      const int64_t steps = counters.steps;
      weights_request.set_have_version(fetched_version);
      weights_request.set_have_incarnation(incarnation);
      weights_request.set_steps_per_s(static_cast<double>(steps - last_poll_steps) /
                                      std::max(1e-3, absl::ToDoubleSeconds(now - last_poll)));
      last_poll = now;
      last_poll_steps = steps;
      auto pulled = PullWeights(*learner, weights_request);
      if (!pulled.ok()) {
        if (absl::Now() >= next_warning) {  // acting goes on with the weights it has
          spdlog::warn("no new weights from the learner at {}: {}", options.learner_address,
                       std::string(pulled.status().message()));
          next_warning = absl::Now() + absl::Seconds(30);
        }
        continue;
      }
      next_warning = absl::InfinitePast();
      if (pulled->has_value()) {
        const int64_t version = (*pulled)->version, updates = (*pulled)->updates;
        const uint64_t from = (*pulled)->incarnation;
        if (auto s = batcher.SetWeights(**std::move(pulled)); !s.ok()) {
          spdlog::error("{}", std::string(s.message()));
          continue;
        }
        if (from != incarnation) {
          spdlog::info("weights v{} from a restarted learner (incarnation {:x})", version, from);
        }
        fetched_version = version;
        learner_updates = updates;
        incarnation = from;
      }
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
      hanabi_sad::GetStatusResponse status;
      if (learner->GetStatus(&context, {}, &status).ok()) {
        learner_version = status.status().weights_version();
      }
    }
  });

  EpisodeSenderOptions sender_options;
  sender_options.replay_address = options.replay_address;
  sender_options.credentials = *sender_credentials;
  sender_options.queue_episodes = ac.send_queue_episodes();
  sender_options.max_message_bytes = max_message;
  sender_options.acknowledged_log_fd = acknowledged_log;
  EpisodeSender sender(sender_options);

  std::vector<std::thread> workers;
  for (const auto& group : groups) {
    workers.emplace_back([&, group] {
      const int rows = group->rows();
      torch::Tensor obs = torch::empty({rows, group->observation_size()});
      torch::Tensor legal = torch::empty({rows, group->num_actions()});
      R2d2Hidden hidden = batcher.InitialHidden(rows);
      std::vector<FinishedGame> finished;
      while (!acting_stop) {
        absl::Time t0 = absl::Now();
        group->WriteInputs(absl::MakeSpan(obs.data_ptr<float>(), obs.numel()),
                           absl::MakeSpan(legal.data_ptr<float>(), legal.numel()));
        counters.engine_ns += Nanos(t0);
        t0 = absl::Now();
        auto reply = batcher.Infer({obs, legal, hidden});
        counters.inference_ns += Nanos(t0);
        if (!reply.ok()) {
          if (reply.status().code() != absl::StatusCode::kCancelled) {
            spdlog::error("{}", std::string(reply.status().message()));
          }
          return;
        }
        hidden = reply->hidden;
        t0 = absl::Now();
        finished.clear();
        group->SetLearnerUpdates(learner_updates);
        group->Act(absl::MakeConstSpan(reply->q.data_ptr<float>(), reply->q.numel()),
                   reply->weights_version, &finished);
        counters.steps += group->num_games();
        counters.engine_ns += Nanos(t0);
        t0 = absl::Now();
        for (FinishedGame& f : finished) {
          const int players = group->num_players();
          hidden.h.narrow(1, f.game * players, players).zero_();
          hidden.c.narrow(1, f.game * players, players).zero_();
          counters.episodes += 1;
          counters.score_sum += f.score;
          for (hanabi_sad::Episode& e : f.episodes) {
            if (!sender.Send(std::move(e))) return;
          }
        }
        counters.sending_ns += Nanos(t0);
      }
    });
  }
  spdlog::info(
      "actor {}: {} threads x {} games of {} (exploration slots {}..{} of {}), "
      "learner {}, replay {}",
      actor_id, threads, games, config.game().ShortDebugString(), first_slot,
      first_slot + slots_here - 1, all_slots, options.learner_address, options.replay_address);

  // The periodic log line, until stopped.
  const absl::Duration log_every = absl::Seconds(ac.log_interval_s());
  absl::Time last = absl::Now();
  int64_t last_steps = 0, last_episodes = 0, last_score = 0, last_engine = 0, last_inference = 0,
          last_sending = 0;
  InferenceBatcher::Stats last_batch;
  while (!stop && !lost) {
    absl::SleepFor(absl::Milliseconds(200));
    if (absl::Now() - last < log_every) continue;
    const double dt = absl::ToDoubleSeconds(absl::Now() - last);
    const int64_t steps = counters.steps, episodes = counters.episodes, score = counters.score_sum,
                  engine = counters.engine_ns, inference = counters.inference_ns,
                  sending = counters.sending_ns;
    const InferenceBatcher::Stats batch = batcher.stats();
    const double busy = static_cast<double>((engine - last_engine) + (inference - last_inference) +
                                            (sending - last_sending));
    const int64_t passes = batch.passes - last_batch.passes;
    const EpisodeSender::Stats sent = sender.stats();
    // The replay's ratio and its rate limiter's waits (an insert held back pauses acting).
    std::string replay_line;
    {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
      hanabi_sad::GetStatsResponse stats;
      if (replay->GetStats(&context, {}, &stats).ok()) {
        replay_line = fmt::format(
            ", replay {:.2f} samples/insert, limiter waits: inserts {:.1f} s samples {:.1f} s",
            stats.stats().samples_per_insert(), stats.stats().insert_wait_s(),
            stats.stats().sample_wait_s());
      }
    }
    spdlog::info(
        "actor: {:.0f} steps/s, {:.1f} episodes/s, mean score {:.2f}, forward batch {:.0f}, "
        "weights v{} ({} updates behind), time: engine {:.0f}% inference {:.0f}% sending {:.0f}%, "
        "queued {} acknowledged {}{}{}",
        (steps - last_steps) / dt, (episodes - last_episodes) / dt,
        episodes > last_episodes
            ? static_cast<double>(score - last_score) / (episodes - last_episodes)
            : 0.0,
        passes > 0 ? static_cast<double>(batch.rows - last_batch.rows) / passes : 0.0,
        batcher.weights_version(),
        std::max<int64_t>(0, learner_version - batcher.weights_version()),
        busy > 0 ? 100 * (engine - last_engine) / busy : 0.0,
        busy > 0 ? 100 * (inference - last_inference) / busy : 0.0,
        busy > 0 ? 100 * (sending - last_sending) / busy : 0.0, sent.queued, sent.acknowledged,
        replay_line, sent.connected ? "" : " (replay server unreachable)");
    last = absl::Now();
    last_steps = steps;
    last_episodes = episodes;
    last_score = score;
    last_engine = engine;
    last_inference = inference;
    last_sending = sending;
    last_batch = batch;
  }

  // Shutdown: stop acting, send what is queued (bounded), join everything.
  acting_stop = true;
  batcher.Close();
  const int64_t unsent = sender.Stop(options.flush_deadline);
  for (std::thread& w : workers) w.join();
  stop_weights.Notify();
  weights_thread.join();
  const EpisodeSender::Stats sent = sender.stats();
  spdlog::info("actor stopped: {} episodes acknowledged, {} unsent", sent.acknowledged, unsent);
  absl::MutexLock lock(&lease_mu);
  return lease_lost;
}

}  // namespace hanabi::actor
