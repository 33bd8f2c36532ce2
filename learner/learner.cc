#include "learner/learner.h"

#include <time.h>

#include <functional>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/rpc/grpc_support.h"
#include "common/rpc/host_port.h"
#include "learner/checkpoints.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

constexpr int64_t kWeightsChunkBytes = 4 << 20;

}  // namespace

absl::StatusOr<std::unique_ptr<Learner>> Learner::Create(const hanabi_sad::RunConfig& config,
                                                         Security security) {
  ASSIGN_OR_RETURN(auto trainer, Trainer::Create(config));
  std::unique_ptr<Learner> learner(new Learner(config, std::move(security)));
  learner->trainer_ = std::move(trainer);
  RETURN_IF_ERROR(learner->StartService());
  bool restored = false;
  if (const std::string& dir = config.learner().checkpoint_dir(); !dir.empty()) {
    ASSIGN_OR_RETURN(restored, RestoreNewestCheckpoint(dir, Trainer::Fingerprint(config),
                                                       learner->trainer_.get()));
    if (restored) {
      spdlog::info("resumed from {} at update {}", dir, learner->trainer_->updates());
      learner->service_->HoldSlotsForRenewals();
    }
  }
  if (const std::string& from = config.learner().init_from(); !restored && !from.empty()) {
    ASSIGN_OR_RETURN(CheckpointPolicy initial, ReadCheckpointPolicy(from));
    if (absl::Status s = learner->trainer_->InitializeFrom(initial.net); !s.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("learner.init_from ", initial.path, ": ", s.message()));
    }
    spdlog::info("networks initialized from {}", initial.path);
  }
  RETURN_IF_ERROR(
      learner->service_->Publish(learner->trainer_->online(), learner->trainer_->updates()));
  if (const std::string& run_dir = config.learner().run_dir(); !run_dir.empty()) {
    ASSIGN_OR_RETURN(auto metrics, MetricsWriter::Create(run_dir));
    learner->metrics_ = std::move(metrics);
  }
  RETURN_IF_ERROR(learner->StartEvaluator());
  RETURN_IF_ERROR(learner->StartHttp());
  spdlog::info("learner listening on port {} ({} parameters on {})", learner->port_,
               learner->trainer_->net_options().NumParameters(), learner->trainer_->device().str());
  return learner;
}

absl::Status Learner::StartService() {
  ASSIGN_OR_RETURN(auto credentials,
                   security_.ServerCredentials(
                       "learner.listen_address", config_.learner().listen_address(),
                       {Role::kActor, Role::kLearner, Role::kViewer}, LearnerServiceImpl::Roles()));
  if (const std::string& http = config_.learner().http_address(); !http.empty()) {
    RETURN_IF_ERROR(security_.CheckListen("learner.http_address", http));
  }
  service_ = std::make_unique<LearnerServiceImpl>(config_, kWeightsChunkBytes, &security_);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config_.learner().listen_address(), credentials, &port_);
  builder.SetMaxSendMessageSize(config_.replay().max_message_bytes());
  SetServerKeepalive(builder);
  builder.RegisterService(service_.get());
  server_ = builder.BuildAndStart();
  if (server_ == nullptr || port_ == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on ", config_.learner().listen_address()));
  }
  return absl::OkStatus();
}

absl::Status Learner::StartEvaluator() {
  if (config_.learner().eval_interval() <= 0) return absl::OkStatus();
  auto evaluator = PeriodicEvaluator::Create(config_, [this](const hanabi_sad::Evaluation& e) {
    service_->SetEvaluation(e);
    if (metrics_ != nullptr) {
      (void)metrics_->Write(e.at_update(), {{"eval/mean_score", e.mean_score()},
                                            {"eval/sem", e.sem()},
                                            {"eval/perfect_rate", e.perfect_rate()}});
    }
  });
  if (!evaluator.ok()) return evaluator.status();
  evaluator_ = *std::move(evaluator);
  return absl::OkStatus();
}

absl::Status Learner::StartHttp() {
  const std::string& address = config_.learner().http_address();
  if (address.empty()) return absl::OkStatus();
  LearnerServiceImpl* service = service_.get();
  std::function<std::string(int64_t)> history;
  if (MetricsWriter* metrics = metrics_.get(); metrics != nullptr) {
    history = [metrics](int64_t from) { return metrics->HistoryJson(from); };
  }
  HttpSecurity http_security;
  if (security_.enabled()) {
    http_security.cert_file = security_.File("server.pem");
    http_security.key_file = security_.File("server.key");
    // The status, metrics and history: people (the viewer token) and the learner's own
    // tooling; an actor's token, which every actor machine holds, reads nothing here.
    http_security.authorize = [this](const std::string& authorization) {
      return security_.CheckCallerHeader(authorization, {Role::kViewer, Role::kLearner});
    };
  }
  auto http = StatusHttpServer::Create(
      address, [service] { return service->Status(); }, std::move(history),
      std::move(http_security));
  if (!http.ok()) return http.status();
  http_ = *std::move(http);
  const std::string host = UrlHost(ParseHostPort(address)->host);  // Create parsed it
  spdlog::info("dashboard at {}://{}:{}/{} (and /status, /metrics)",
               security_.enabled() ? "https" : "http", host, http_->port(),
               security_.enabled() ? "#token=VIEWER_TOKEN" : "");
  return absl::OkStatus();
}

absl::Status Learner::Checkpoint() {
  const std::string& dir = config_.learner().checkpoint_dir();
  if (dir.empty()) return absl::OkStatus();
  // Never a checkpoint of non-finite weights: it would be resumed, published and evaluated.
  if (absl::Status s = trainer_->CheckFinite(); !s.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("no checkpoint at update ", trainer_->updates(), ": ", s.message()));
  }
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

absl::Status Learner::PeriodicCheckpoint(Progress& p) {
  // Weights that are not finite do not mend by waiting: that ends training at once.
  RETURN_IF_ERROR(trainer_->CheckFinite());
  const absl::Time now = absl::Now();
  const absl::Status s = Checkpoint();
  if (s.ok()) {
    if (p.checkpoint_failing_since != absl::InfiniteFuture()) {
      spdlog::info("checkpoints are written again, after failing for {}",
                   absl::FormatDuration(absl::Trunc(now - p.checkpoint_failing_since,
                                                    absl::Seconds(1))));
    }
    p.checkpoint_failing_since = absl::InfiniteFuture();
    p.last_checkpoint_error.clear();
    p.checkpointed_updates = trainer_->updates();
    p.next_checkpoint = absl::Now() + p.checkpoint_every;
    return absl::OkStatus();
  }
  ++p.checkpoints_failed;
  p.last_checkpoint_error = std::string(s.message());
  // 10 s (or the interval, when shorter), doubling up to the interval (10 minutes at most).
  const absl::Duration first_retry = std::min(absl::Seconds(10), p.checkpoint_every);
  const absl::Duration longest = std::min(std::max(first_retry, p.checkpoint_every),
                                          absl::Minutes(10));
  if (p.checkpoint_failing_since == absl::InfiniteFuture()) {
    p.checkpoint_failing_since = now;
    p.checkpoint_backoff = first_retry;
  } else {
    p.checkpoint_backoff = std::min(p.checkpoint_backoff * 2, longest);
  }
  const absl::Duration failing = now - p.checkpoint_failing_since;
  const int timeout_s = config_.learner().checkpoint_failure_timeout_s();
  if (timeout_s > 0 && failing >= absl::Seconds(timeout_s)) {
    return absl::FailedPreconditionError(absl::StrCat(
        "checkpoints have failed for ", absl::FormatDuration(absl::Trunc(failing, absl::Seconds(1))),
        " (", p.checkpoints_failed, " failures; learner.checkpoint_failure_timeout_s is ",
        timeout_s, "), the latest: ", s.message()));
  }
  spdlog::error("checkpoint failed ({}); training goes on, the next try in {}",
                p.last_checkpoint_error, absl::FormatDuration(p.checkpoint_backoff));
  p.next_checkpoint = now + p.checkpoint_backoff;
  return absl::OkStatus();
}

absl::Status Learner::FinalCheckpoint(const Progress& p, absl::Status result) {
  if (config_.learner().checkpoint_dir().empty() ||
      trainer_->updates() == p.checkpointed_updates) {
    return result;
  }
  absl::Status s = Checkpoint();
  if (s.ok()) return result;
  if (result.ok()) return s;
  spdlog::error("the final checkpoint failed too: {}", std::string(s.message()));
  return result;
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

absl::StatusOr<std::unique_ptr<hanabi_sad::ReplayService::Stub>> Learner::ConnectToReplay(
    const std::atomic<bool>& stop) {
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
  ASSIGN_OR_RETURN(auto credentials, security_.ChannelCredentials(Role::kLearner));
  auto stub =
      hanabi_sad::ReplayService::NewStub(grpc::CreateCustomChannel(address, credentials, args));
  auto refused = [&](const grpc::Status& status) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the replay server at ", address, " refuses this learner: ", status.error_message()));
  };
  hanabi_sad::GetConfigResponse response;
  const grpc::Status status = WaitForService(
      absl::StrCat("the replay server at ", address), stop,
      [&](grpc::ClientContext& context) { return stub->GetConfig(&context, {}, &response); });
  if (IsPermanentRefusal(status)) return refused(status);
  if (!status.ok()) return absl::CancelledError("stopped while waiting for the replay server");
  if (!SameGame(response.config().game(), config_.game())) {
    return absl::FailedPreconditionError(
        absl::StrCat("the replay server at ", address, " serves another game (",
                     GameIdentity(response.config().game()), "); this learner trains ",
                     GameIdentity(config_.game())));
  }
  if (absl::Status s = CheckReplayAgreement(config_, response.config()); !s.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the replay server at ", address, ": ", s.message()));
  }
  // Sampling and priorities take the learner's token, which GetConfig does not check: an empty
  // priority update asks whether this one is it.
  grpc::ClientContext probe;
  probe.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  hanabi_sad::UpdatePrioritiesResponse ignored;
  const grpc::Status allowed = stub->UpdatePriorities(&probe, {}, &ignored);
  if (IsPermanentRefusal(allowed)) return refused(allowed);
  spdlog::info("connected to the replay server at {}", address);
  return stub;
}

absl::Status Learner::Run(const std::atomic<bool>& stop) {
  auto replay = ConnectToReplay(stop);
  if (absl::IsCancelled(replay.status())) return absl::OkStatus();
  if (!replay.ok()) return replay.status();
  // A step on the CPU keeps its cores busy, so by default the training thread unpacks between
  // steps there (see TrainingPipeline::Unpacking).
  const std::string& unpacking = config_.learner().unpacking();
  const bool in_step =
      unpacking == "in_step" || (unpacking == "auto" && trainer_->device().is_cpu());
  ASSIGN_OR_RETURN(auto pipeline,
                   TrainingPipeline::Create(config_, replay->get(),
                                            in_step ? TrainingPipeline::Unpacking::kInNext
                                                    : TrainingPipeline::Unpacking::kAhead));

  Progress p;
  p.started = p.logged_at = absl::Now();
  p.cpu_at_start = CpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
  p.updates_at_start = p.logged_updates = trainer_->updates();
  p.next_log = p.started + absl::Seconds(config_.learner().log_interval_s());
  p.checkpoint_every = config_.learner().checkpoint_interval_s() > 0
                           ? absl::Seconds(config_.learner().checkpoint_interval_s())
                           : absl::InfiniteDuration();
  p.next_checkpoint = p.started + p.checkpoint_every;
  p.checkpointed_updates = trainer_->updates();
  absl::Status result = Train(stop, *pipeline, p);

  timing_.total_s = absl::ToDoubleSeconds(absl::Now() - p.started);
  timing_.waiting_for_data_s = absl::ToDoubleSeconds(p.waiting);
  timing_.unpacking_s = absl::ToDoubleSeconds(p.unpacking);
  timing_.updates = trainer_->updates() - p.updates_at_start;
  timing_.process_cpu_s = CpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - p.cpu_at_start;
  // The checkpoint first, right after the update in flight: nothing learned is lost on
  // shutdown, and it is written whatever the replay server does meanwhile and whatever ended
  // training (a stop, a replay that refuses the learner, a diverged run: its weights are the
  // last finite step's). Then the pipeline stops, sending the priorities still queued within
  // its drain time, so that the whole stop fits the grace period the manifests give
  // (deploy/k8s, docker-compose: 2 minutes).
  result = FinalCheckpoint(p, std::move(result));
  const TrainingPipeline::CpuTimes cpu = pipeline->Stop();
  timing_.sampler_cpu_s = cpu.sampler_s;
  timing_.unpacker_cpu_s = cpu.unpacker_s;
  timing_.updater_cpu_s = cpu.updater_s;
  spdlog::info("learner stopped after {} updates", trainer_->updates());
  return result;
}

absl::Status Learner::Train(const std::atomic<bool>& stop, TrainingPipeline& pipeline,
                            Progress& p) {
  const int64_t max_updates = config_.learner().max_updates();
  while (!stop && (max_updates == 0 || trainer_->updates() - p.updates_at_start < max_updates)) {
    const absl::Time wait_start = absl::Now();
    auto next = pipeline.Next(absl::Milliseconds(200));
    p.waiting += absl::Now() - wait_start;
    if (!next.ok()) return next.status();
    if (next->has_value()) {
      p.waiting -= absl::Seconds((*next)->unpack_s);
      p.unpacking += absl::Seconds((*next)->unpack_s);
    }
    if (!next->has_value()) {
      WarmingUp(pipeline, p);
      continue;
    }
    RETURN_IF_ERROR(Step(**next, pipeline, p));
  }
  return absl::OkStatus();
}

absl::Status Learner::Step(TrainingPipeline::Prepared& next, TrainingPipeline& pipeline,
                           Progress& p) {
  const hanabi_sad::LearnerConfig& l = config_.learner();
  p.replay_size = next.replay_size;
  // Versions are update counts: the lag in versions is the lag in updates over the publish
  // interval.
  p.data_lag =
      (static_cast<double>(service_->version()) - next.mean_weights_version) / l.publish_interval();
  ASSIGN_OR_RETURN(auto stats, trainer_->Step(next.batch));
  if (!stats.applied) return SkippedStep(stats, pipeline, p);
  p.last = stats;
  service_->UpdateStatus(StatusOf(p, pipeline.replay_stats()));
  pipeline.Update(std::move(next.batch.keys), stats.priorities);
  const int64_t updates = trainer_->updates();
  if (updates % l.publish_interval() == 0) {
    RETURN_IF_ERROR(service_->Publish(trainer_->online(), updates));
  }
  if (evaluator_ != nullptr && updates % l.eval_interval() == 0) {
    evaluator_->Submit(trainer_->online(), updates);
  }
  // While checkpoints fail, the next try waits for its back-off, not the update count.
  const bool failing = p.checkpoint_failing_since != absl::InfiniteFuture();
  if (!l.checkpoint_dir().empty() && ((!failing && updates % l.checkpoint_interval() == 0) ||
                                      absl::Now() >= p.next_checkpoint)) {
    RETURN_IF_ERROR(PeriodicCheckpoint(p));
  }
  if (absl::Now() >= p.next_log) LogProgress(p);
  return absl::OkStatus();
}

absl::Status Learner::SkippedStep(const StepStats& stats, TrainingPipeline& pipeline,
                                  Progress& p) {
  service_->UpdateStatus(StatusOf(p, pipeline.replay_stats()));
  const int64_t in_a_row = trainer_->consecutive_nonfinite_steps();
  const int64_t limit = config_.learner().max_nonfinite_steps();
  if (in_a_row >= limit) {
    return absl::FailedPreconditionError(absl::StrCat(
        "training has diverged: ", in_a_row,
        " steps in a row had a loss or gradient norm that is not finite (the latest: loss ",
        stats.loss, ", gradient norm ", stats.grad_norm,
        "; learner.max_nonfinite_steps is ", limit, "). The weights are those of update ",
        trainer_->updates(), ", the last finite step; resume from its checkpoint with a lower "
        "learner.learning_rate or learner.max_grad_norm"));
  }
  if (absl::Now() >= p.next_nonfinite_warning) {
    spdlog::warn(
        "learner: skipped a training step whose loss ({}) or gradient norm ({}) is not finite; "
        "{} skipped so far, {} in a row (the learner stops at {})",
        stats.loss, stats.grad_norm, trainer_->skipped_nonfinite_steps(), in_a_row, limit);
    p.next_nonfinite_warning = absl::Now() + absl::Seconds(config_.learner().log_interval_s());
  }
  return absl::OkStatus();
}

void Learner::WarmingUp(TrainingPipeline& pipeline, Progress& p) {
  // Only before the first batch: later, a gap in the batches is the replay's rate limiter or a
  // reconnect, which the replay's and the sampler's own lines tell.
  if (trainer_->updates() > p.updates_at_start) return;
  const hanabi_sad::ReplayStats replay = pipeline.replay_stats();
  p.replay_size = replay.size();
  service_->UpdateStatus(StatusOf(p, replay));
  if (absl::Now() < p.next_log) return;
  spdlog::info(
      "learner: waiting for the replay to fill: {} of {} episodes (replay.min_size_to_sample), "
      "inserts {:.1f}/s",
      replay.size(), config_.replay().min_size_to_sample(), replay.insert_rate());
  p.next_log = absl::Now() + absl::Seconds(config_.learner().log_interval_s());
}

hanabi_sad::LearnerStatus Learner::StatusOf(const Progress& p,
                                            const hanabi_sad::ReplayStats& replay) const {
  hanabi_sad::LearnerStatus status;
  const double elapsed = absl::ToDoubleSeconds(absl::Now() - p.started);
  // The rate over the latest log interval; since the start before the first.
  const double rate = p.recent_rate.value_or((trainer_->updates() - p.updates_at_start) / elapsed);
  status.set_updates(trainer_->updates());
  status.set_updates_per_s(rate);
  status.set_samples_per_s(rate * config_.learner().batch_size());
  status.set_loss(p.last.loss);
  status.set_mean_q(p.last.mean_q);
  status.set_grad_norm(p.last.grad_norm);
  double sum = 0;
  for (double priority : p.last.priorities) sum += priority;
  status.set_mean_priority(p.last.priorities.empty() ? 0 : sum / p.last.priorities.size());
  status.set_replay_size(p.replay_size);
  status.set_waiting_for_data(absl::ToDoubleSeconds(p.waiting) / elapsed);
  status.set_replay_insert_rate(replay.insert_rate());
  status.set_replay_sample_rate(replay.sample_rate());
  status.set_data_lag_versions(p.data_lag);
  status.set_replay_samples_per_insert(replay.samples_per_insert());
  status.set_replay_insert_wait_s(replay.insert_wait_s());
  status.set_replay_sample_wait_s(replay.sample_wait_s());
  status.set_skipped_nonfinite_steps(trainer_->skipped_nonfinite_steps());
  status.set_checkpoints_failed(p.checkpoints_failed);
  if (p.checkpoint_failing_since != absl::InfiniteFuture()) {
    status.set_checkpoint_failing_s(absl::ToDoubleSeconds(absl::Now() - p.checkpoint_failing_since));
    status.set_last_checkpoint_error(p.last_checkpoint_error);
  }
  return status;
}

void Learner::LogProgress(Progress& p) {
  const absl::Time now = absl::Now();
  const double rate =
      (trainer_->updates() - p.logged_updates) / absl::ToDoubleSeconds(now - p.logged_at);
  spdlog::info(
      "learner: {} updates ({:.1f}/s) loss {:.4f} mean Q {:.3f} grad norm {:.2f} replay {} "
      "weights v{} data lag {:.1f} versions waiting for data {:.0f}%",
      trainer_->updates(), rate, p.last.loss, p.last.mean_q, p.last.grad_norm, p.replay_size,
      service_->version(), p.data_lag,
      100 * absl::ToDoubleSeconds(p.waiting) / absl::ToDoubleSeconds(now - p.started));
  p.recent_rate = rate;
  hanabi_sad::LearnerStatus status = service_->Status();
  status.set_updates_per_s(rate);
  status.set_samples_per_s(rate * config_.learner().batch_size());
  WriteMetrics(status);
  p.logged_updates = trainer_->updates();
  p.logged_at = now;
  p.next_log = now + absl::Seconds(config_.learner().log_interval_s());
}

}  // namespace hanabi::learner
