#include "learner/learner.h"

#include <time.h>

#include <functional>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/blocking_queue.h"
#include "learner/checkpoints.h"
#include "learner/training_batch.h"
#include "proto/replay_service.grpc.pb.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

// CPU seconds used so far by the calling thread (CLOCK_THREAD_CPUTIME_ID) or the process.
double CpuSeconds(clockid_t clock) {
  timespec t{};
  clock_gettime(clock, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

constexpr int64_t kWeightsChunkBytes = 4 << 20;

struct PriorityUpdate {
  std::vector<uint64_t> keys;
  std::vector<double> priorities;
};

// The sampler's stream, cancellable from another thread.
class SampleStream {
 public:
  void Cancel() {
    absl::MutexLock lock(&mu_);
    cancelled_ = true;
    if (context_ != nullptr) context_->TryCancel();
  }
  // Streams batches into `out` until cancelled, reconnecting after errors.
  void Run(hanabi_sad::ReplayService::Stub* stub, int batch_size,
           BlockingQueue<hanabi_sad::SampleEpisodesResponse>* out) {
    absl::Duration backoff = absl::Milliseconds(200);
    while (true) {
      grpc::ClientContext context;
      {
        absl::MutexLock lock(&mu_);
        if (cancelled_) return;
        context_ = &context;
      }
      hanabi_sad::SampleEpisodesRequest request;
      request.set_batch_size(batch_size);
      auto reader = stub->SampleEpisodes(&context, request);
      hanabi_sad::SampleEpisodesResponse response;
      bool got = false;
      while (reader->Read(&response)) {
        got = true;
        if (!out->Push(std::move(response))) break;
        response = {};
      }
      const grpc::Status status = reader->Finish();
      {
        absl::MutexLock lock(&mu_);
        context_ = nullptr;
        if (cancelled_) return;
      }
      if (got) backoff = absl::Milliseconds(200);
      spdlog::warn("sample stream ended ({}); reconnecting in {}", status.error_message(),
                   absl::FormatDuration(backoff));
      absl::SleepFor(backoff);
      backoff = std::min(backoff * 2, absl::Seconds(10));
    }
  }

 private:
  absl::Mutex mu_;
  grpc::ClientContext* context_ ABSL_GUARDED_BY(mu_) = nullptr;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace

absl::StatusOr<std::unique_ptr<Learner>> Learner::Create(const hanabi_sad::RunConfig& config,
                                                         Security security) {
  auto trainer = Trainer::Create(config);
  if (!trainer.ok()) return trainer.status();
  std::unique_ptr<Learner> learner(new Learner(config, std::move(security)));
  learner->trainer_ = *std::move(trainer);
  auto credentials = learner->security_.ServerCredentials(
      "learner.listen_address", config.learner().listen_address(),
      {Role::kActor, Role::kLearner, Role::kViewer});
  if (!credentials.ok()) return credentials.status();
  if (!config.learner().http_address().empty()) {
    if (auto s =
            learner->security_.CheckListen("learner.http_address", config.learner().http_address());
        !s.ok()) {
      return s;
    }
  }
  learner->service_ =
      std::make_unique<LearnerServiceImpl>(config, kWeightsChunkBytes, &learner->security_);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.learner().listen_address(), *credentials, &learner->port_);
  builder.SetMaxSendMessageSize(config.replay().max_message_bytes());
  builder.RegisterService(learner->service_.get());
  learner->server_ = builder.BuildAndStart();
  if (learner->server_ == nullptr || learner->port_ == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on ", config.learner().listen_address()));
  }
  if (const std::string& dir = config.learner().checkpoint_dir(); !dir.empty()) {
    auto restored =
        RestoreNewestCheckpoint(dir, Trainer::Fingerprint(config), learner->trainer_.get());
    if (!restored.ok()) return restored.status();
    if (*restored) {
      spdlog::info("resumed from {} at update {}", dir, learner->trainer_->updates());
      learner->service_->HoldSlotsForRenewals();
    }
  }
  learner->service_->Publish(learner->trainer_->online(), learner->trainer_->updates());
  const hanabi_sad::LearnerConfig& l = config.learner();
  if (!l.run_dir().empty()) {
    auto metrics = MetricsWriter::Create(l.run_dir());
    if (!metrics.ok()) return metrics.status();
    learner->metrics_ = *std::move(metrics);
  }
  if (l.eval_interval() > 0) {
    Learner* self = learner.get();
    auto evaluator = PeriodicEvaluator::Create(config, [self](const hanabi_sad::Evaluation& e) {
      self->service_->SetEvaluation(e);
      if (self->metrics_ != nullptr) {
        (void)self->metrics_->Write(e.at_update(), {{"eval/mean_score", e.mean_score()},
                                                    {"eval/sem", e.sem()},
                                                    {"eval/perfect_rate", e.perfect_rate()}});
      }
    });
    if (!evaluator.ok()) return evaluator.status();
    learner->evaluator_ = *std::move(evaluator);
  }
  if (!l.http_address().empty()) {
    LearnerServiceImpl* service = learner->service_.get();
    std::function<std::string(int64_t)> history;
    if (MetricsWriter* metrics = learner->metrics_.get(); metrics != nullptr) {
      history = [metrics](int64_t from) { return metrics->HistoryJson(from); };
    }
    HttpSecurity http_security;
    const Security& security = learner->security_;
    if (security.enabled()) {
      http_security.cert_file = security.File("server.pem");
      http_security.key_file = security.File("server.key");
      http_security.authorize = [&security](const std::string& authorization) {
        return security.AuthorizeHeader(authorization);
      };
    }
    auto http = StatusHttpServer::Create(
        l.http_address(), [service] { return service->Status(); }, std::move(history),
        std::move(http_security));
    if (!http.ok()) return http.status();
    learner->http_ = *std::move(http);
    spdlog::info("dashboard at {}://{}:{}/{} (and /status, /metrics)",
                 security.enabled() ? "https" : "http",
                 l.http_address().substr(0, l.http_address().rfind(':')), learner->http_->port(),
                 security.enabled() ? "#token=VIEWER_TOKEN" : "");
  }
  spdlog::info("learner listening on port {} ({} parameters on {})", learner->port_,
               learner->trainer_->net_options().NumParameters(), learner->trainer_->device().str());
  return learner;
}

absl::Status Learner::Checkpoint() {
  const std::string& dir = config_.learner().checkpoint_dir();
  if (dir.empty()) return absl::OkStatus();
  if (auto s = WriteCheckpoint(dir, config_.learner().keep_checkpoints(),
                               Trainer::Fingerprint(config_), trainer_.get());
      !s.ok()) {
    return s;
  }
  spdlog::info("checkpoint at update {} in {}", trainer_->updates(), dir);
  return absl::OkStatus();
}

Learner::~Learner() {
  evaluator_.reset();  // its callback uses the service and the metrics writer
  http_.reset();
  if (server_ != nullptr) server_->Shutdown(std::chrono::system_clock::now());
}

void Learner::WriteMetrics(const hanabi_sad::LearnerStatus& status) {
  if (metrics_ == nullptr) return;
  const absl::Status s = metrics_->Write(
      status.updates(), {{"train/loss", status.loss()},
                         {"train/mean_q", status.mean_q()},
                         {"train/grad_norm", status.grad_norm()},
                         {"train/mean_priority", status.mean_priority()},
                         {"train/updates_per_s", status.updates_per_s()},
                         {"train/samples_per_s", status.samples_per_s()},
                         {"train/waiting_for_data", status.waiting_for_data()},
                         {"replay/size", static_cast<double>(status.replay_size())},
                         {"replay/insert_rate", status.replay_insert_rate()},
                         {"replay/sample_rate", status.replay_sample_rate()},
                         {"replay/samples_per_insert", status.replay_samples_per_insert()},
                         {"actors/steps_per_s", status.actor_steps_per_s()},
                         {"train/data_lag_versions", status.data_lag_versions()},
                         {"weights/version", static_cast<double>(status.weights_version())}});
  if (!s.ok()) spdlog::warn("metrics: {}", std::string(s.message()));
}

absl::Status Learner::Run(const std::atomic<bool>& stop) {
  const std::string address = config_.learner().replay_address().empty()
                                  ? config_.replay().listen_address()
                                  : config_.learner().replay_address();
  grpc::ChannelArguments args = ClientChannelArguments(config_.replay().max_message_bytes());
  // The sample stream's flow-control window stays at 64 KB (no BDP growth): the server streams
  // batches as fast as the window allows, and with a grown window hundreds of small batches
  // waited in flight, so the learner trained on samples (and priorities) hundreds of updates
  // old (measured on the matrix game: a data lag of ~500 versions, ~70 with this window). The
  // learner's own queue still holds a few batches ahead.
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 64 * 1024);
  auto credentials = security_.ChannelCredentials(Role::kLearner);
  if (!credentials.ok()) return credentials.status();
  auto stub =
      hanabi_sad::ReplayService::NewStub(grpc::CreateCustomChannel(address, *credentials, args));

  // Wait for the replay server and check its game.
  absl::Time next_note = absl::Now();
  while (!stop) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    hanabi_sad::GetConfigResponse response;
    const grpc::Status status = stub->GetConfig(&context, {}, &response);
    if (status.ok()) {
      if (!SameGame(response.config().game(), config_.game())) {
        return absl::FailedPreconditionError(
            absl::StrCat("the replay server at ", address, " serves another game (",
                         GameIdentity(response.config().game()), "); this learner trains ",
                         GameIdentity(config_.game())));
      }
      // Sampling and priorities take the learner's token, which GetConfig does not check: an
      // empty priority update asks whether this one is it.
      grpc::ClientContext probe;
      probe.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
      hanabi_sad::UpdatePrioritiesResponse ignored;
      const grpc::Status allowed = stub->UpdatePriorities(&probe, {}, &ignored);
      if (IsPermanentRefusal(allowed)) {
        return absl::FailedPreconditionError(absl::StrCat(
            "the replay server at ", address, " refuses this learner: ", allowed.error_message()));
      }
      spdlog::info("connected to the replay server at {}", address);
      break;
    }
    if (IsPermanentRefusal(status)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the replay server at ", address, " refuses this learner: ", status.error_message()));
    }
    if (absl::Now() >= next_note) {
      spdlog::info("waiting for the replay server at {} ({})", address, status.error_message());
      next_note = absl::Now() + absl::Seconds(10);
    }
    absl::SleepFor(absl::Milliseconds(500));
  }
  if (stop) return absl::OkStatus();

  auto env = CreateEnvironment(config_.game(), 1);
  if (!env.ok()) return env.status();
  auto shape = SequenceShapeOf(config_);
  if (!shape.ok()) return shape.status();

  BlockingQueue<hanabi_sad::SampleEpisodesResponse> batches(4);
  BlockingQueue<PriorityUpdate> updates(16);
  SampleStream stream;
  // Each pipeline thread's CPU time, set as it ends (read after the joins).
  double sampler_cpu = 0, unpacker_cpu = 0, updater_cpu = 0;
  std::thread sampler([&] {
    stream.Run(stub.get(), config_.learner().batch_size(), &batches);
    sampler_cpu = CpuSeconds(CLOCK_THREAD_CPUTIME_ID);
  });
  // The updater thread also polls the replay's rates for the status, every few seconds, so the
  // training thread never waits on that call.
  std::atomic<double> insert_rate{0}, sample_rate{0}, samples_per_insert{0}, insert_wait{0},
      sample_wait{0};
  std::thread updater([&] {
    absl::Time next_replay_stats = absl::Now();
    while (auto u = updates.Pop()) {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
      hanabi_sad::UpdatePrioritiesRequest request;
      for (size_t i = 0; i < u->keys.size(); ++i) {
        request.add_keys(u->keys[i]);
        request.add_priorities(u->priorities[i]);
      }
      hanabi_sad::UpdatePrioritiesResponse response;
      const grpc::Status s = stub->UpdatePriorities(&context, request, &response);
      if (!s.ok()) spdlog::warn("priority update failed: {}", s.error_message());
      if (absl::Now() >= next_replay_stats) {
        grpc::ClientContext stats_context;
        stats_context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
        hanabi_sad::GetStatsResponse stats;
        if (stub->GetStats(&stats_context, {}, &stats).ok()) {
          insert_rate = stats.stats().insert_rate();
          sample_rate = stats.stats().sample_rate();
          samples_per_insert = stats.stats().samples_per_insert();
          insert_wait = stats.stats().insert_wait_s();
          sample_wait = stats.stats().sample_wait_s();
        }
        next_replay_stats = absl::Now() + absl::Seconds(5);
      }
    }
    updater_cpu = CpuSeconds(CLOCK_THREAD_CPUTIME_ID);
  });

  // Unpacking into float tensors runs ahead of the training step on its own thread.
  struct Prepared {
    TrainingBatch batch;
    int64_t replay_size = 0;
    double mean_weights_version = 0;  // of the policies that played the episodes
  };
  BlockingQueue<Prepared> prepared(2);
  absl::Mutex error_mu;
  absl::Status batch_error;  // guarded by error_mu
  std::thread batcher([&] {
    while (auto response = batches.Pop()) {
      std::vector<const hanabi_sad::Episode*> episodes;
      std::vector<uint64_t> keys;
      std::vector<double> probabilities;
      for (const auto& s : response->episodes()) {
        episodes.push_back(&s.episode());
        keys.push_back(s.key());
        probabilities.push_back(s.probability());
      }
      auto batch = MakeTrainingBatch(**env, *shape, episodes, keys, probabilities,
                                     response->replay_size(), config_.replay().beta());
      if (!batch.ok()) {
        absl::MutexLock lock(&error_mu);
        batch_error = batch.status();
        break;
      }
      double versions = 0;
      for (const hanabi_sad::Episode* e : episodes) versions += e->weights_version();
      const double mean_version = episodes.empty() ? 0 : versions / episodes.size();
      if (!prepared.Push({*std::move(batch), response->replay_size(), mean_version})) break;
    }
    prepared.Close();
    unpacker_cpu = CpuSeconds(CLOCK_THREAD_CPUTIME_ID);
  });

  absl::Status result = absl::OkStatus();
  const absl::Duration log_every = absl::Seconds(config_.learner().log_interval_s());
  absl::Time next_log = absl::Now() + log_every;
  int64_t logged_updates = trainer_->updates();
  absl::Time logged_at = absl::Now();
  StepStats last;
  int64_t replay_size = 0;
  double data_lag = 0;
  const int64_t max_updates = config_.learner().max_updates();
  const absl::Time started = absl::Now();
  const double cpu_at_start = CpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
  const int64_t updates_at_start = trainer_->updates();
  absl::Duration waiting;
  std::optional<double> recent_rate;  // updates/s over the latest log interval
  const absl::Duration checkpoint_every =
      config_.learner().checkpoint_interval_s() > 0
          ? absl::Seconds(config_.learner().checkpoint_interval_s())
          : absl::InfiniteDuration();
  absl::Time next_checkpoint = absl::Now() + checkpoint_every;
  while (!stop && result.ok() &&
         (max_updates == 0 || trainer_->updates() - updates_at_start < max_updates)) {
    const absl::Time wait_start = absl::Now();
    auto next = prepared.Pop(absl::Milliseconds(200));
    waiting += absl::Now() - wait_start;
    if (!next) {
      absl::MutexLock lock(&error_mu);
      result = batch_error;
      continue;
    }
    replay_size = next->replay_size;
    // Versions are update counts: the lag in versions is the lag in updates over the publish
    // interval.
    data_lag = (static_cast<double>(service_->version()) - next->mean_weights_version) /
               config_.learner().publish_interval();
    auto stats = trainer_->Step(next->batch);
    if (!stats.ok()) {
      result = stats.status();
      break;
    }
    last = *stats;
    {
      hanabi_sad::LearnerStatus status;
      const double elapsed = absl::ToDoubleSeconds(absl::Now() - started);
      const int64_t done = trainer_->updates() - updates_at_start;
      // The rate over the latest log interval; since the start before the first.
      const double rate = recent_rate.value_or(done / elapsed);
      status.set_updates(trainer_->updates());
      status.set_updates_per_s(rate);
      status.set_samples_per_s(rate * config_.learner().batch_size());
      status.set_loss(last.loss);
      status.set_mean_q(last.mean_q);
      status.set_grad_norm(last.grad_norm);
      double sum = 0;
      for (double p : last.priorities) sum += p;
      status.set_mean_priority(last.priorities.empty() ? 0 : sum / last.priorities.size());
      status.set_replay_size(replay_size);
      status.set_waiting_for_data(absl::ToDoubleSeconds(waiting) / elapsed);
      status.set_replay_insert_rate(insert_rate);
      status.set_replay_sample_rate(sample_rate);
      status.set_data_lag_versions(data_lag);
      status.set_replay_samples_per_insert(samples_per_insert);
      status.set_replay_insert_wait_s(insert_wait);
      status.set_replay_sample_wait_s(sample_wait);
      service_->UpdateStatus(status);
    }
    updates.Push({next->batch.keys, stats->priorities});
    if (trainer_->updates() % config_.learner().publish_interval() == 0) {
      service_->Publish(trainer_->online(), trainer_->updates());
    }
    if (evaluator_ != nullptr && trainer_->updates() % config_.learner().eval_interval() == 0) {
      evaluator_->Submit(trainer_->online(), trainer_->updates());
    }
    if (!config_.learner().checkpoint_dir().empty() &&
        (trainer_->updates() % config_.learner().checkpoint_interval() == 0 ||
         absl::Now() >= next_checkpoint)) {
      result = Checkpoint();
      next_checkpoint = absl::Now() + checkpoint_every;
    }
    if (absl::Now() >= next_log) {
      const double rate =
          (trainer_->updates() - logged_updates) / absl::ToDoubleSeconds(absl::Now() - logged_at);
      spdlog::info(
          "learner: {} updates ({:.1f}/s) loss {:.4f} mean Q {:.3f} grad norm {:.2f} replay {} "
          "weights v{} data lag {:.1f} versions waiting for data {:.0f}%",
          trainer_->updates(), rate, last.loss, last.mean_q, last.grad_norm, replay_size,
          service_->version(), data_lag,
          100 * absl::ToDoubleSeconds(waiting) / absl::ToDoubleSeconds(absl::Now() - started));
      recent_rate = rate;
      hanabi_sad::LearnerStatus status = service_->Status();
      status.set_updates_per_s(rate);
      status.set_samples_per_s(rate * config_.learner().batch_size());
      WriteMetrics(status);
      logged_updates = trainer_->updates();
      logged_at = absl::Now();
      next_log = absl::Now() + log_every;
    }
  }
  timing_.total_s = absl::ToDoubleSeconds(absl::Now() - started);
  timing_.waiting_for_data_s = absl::ToDoubleSeconds(waiting);
  timing_.updates = trainer_->updates() - updates_at_start;
  timing_.process_cpu_s = CpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - cpu_at_start;
  stream.Cancel();
  batches.Close();
  prepared.Close();
  sampler.join();
  batcher.join();
  updates.Close();
  updater.join();
  timing_.sampler_cpu_s = sampler_cpu;
  timing_.unpacker_cpu_s = unpacker_cpu;
  timing_.updater_cpu_s = updater_cpu;
  if (result.ok()) result = Checkpoint();  // nothing learned is lost on shutdown
  spdlog::info("learner stopped after {} updates", trainer_->updates());
  return result;
}

}  // namespace hanabi::learner
