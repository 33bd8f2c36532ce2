#include "learner/training_pipeline.h"

#include <algorithm>
#include <utility>

#include "common/base/status_macros.h"
#include "common/rpc/grpc_security.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

constexpr absl::Duration kReplayStatsEvery = absl::Seconds(5);
// How long Stop lets the updater send the priorities still queued.
constexpr absl::Duration kStopDrain = absl::Seconds(5);

}  // namespace

double CpuSeconds(clockid_t clock) {
  timespec t{};
  clock_gettime(clock, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

absl::StatusOr<std::unique_ptr<TrainingPipeline>> TrainingPipeline::Create(
    const hanabi_sad::RunConfig& config, hanabi_sad::ReplayService::Stub* replay,
    Unpacking unpacking) {
  ASSIGN_OR_RETURN(auto env, CreateEnvironment(config.game(), 1));
  ASSIGN_OR_RETURN(auto shape, SequenceShapeOf(config));
  return std::unique_ptr<TrainingPipeline>(
      new TrainingPipeline(config, replay, std::move(env), shape, unpacking));
}

TrainingPipeline::TrainingPipeline(const hanabi_sad::RunConfig& config,
                                   hanabi_sad::ReplayService::Stub* replay,
                                   std::unique_ptr<Environment> env, GameShape shape,
                                   Unpacking unpacking)
    : config_(config),
      replay_(replay),
      env_(std::move(env)),
      shape_(shape),
      unpacking_(unpacking),
      pool_(shape_) {
  sampler_ = std::thread([this] { Sample(); });
  if (unpacking_ == Unpacking::kAhead) unpacker_ = std::thread([this] { Unpack(); });
  updater_ = std::thread([this] { SendUpdates(); });
}

TrainingPipeline::~TrainingPipeline() { Stop(); }

TrainingPipeline::CpuTimes TrainingPipeline::Stop() {
  if (!stopped_) {
    stopped_ = true;
    {
      absl::MutexLock lock(&mu_);
      cancelled_ = true;
      if (sample_context_ != nullptr) sample_context_->TryCancel();
    }
    sampled_.Close();
    prepared_.Close();
    sampler_.join();
    if (unpacker_.joinable()) unpacker_.join();
    {
      absl::MutexLock lock(&mu_);
      drain_until_ = absl::Now() + kStopDrain;
    }
    updates_.Close();  // after the last Update: the updater sends what is queued, then ends
    // A call to a replay that vanished would hold the stop until its deadline: cancelled once
    // the drain time is over.
    if (!updater_done_.WaitForNotificationWithTimeout(kStopDrain + absl::Milliseconds(100))) {
      absl::MutexLock lock(&mu_);
      if (update_context_ != nullptr) update_context_->TryCancel();
    }
    updater_.join();
  }
  absl::MutexLock lock(&mu_);
  CpuTimes cpu = cpu_;
  if (unpacking_ == Unpacking::kInNext) cpu.unpacker_s = next_unpack_cpu_s_;
  return cpu;
}

absl::StatusOr<std::optional<TrainingPipeline::Prepared>> TrainingPipeline::Next(
    absl::Duration timeout) {
  {
    absl::MutexLock lock(&mu_);
    if (!error_.ok()) return error_;
  }
  if (unpacking_ == Unpacking::kInNext) return UnpackNext(timeout);
  std::optional<Prepared> next = prepared_.Pop(timeout);
  if (next) return next;
  absl::MutexLock lock(&mu_);
  if (!error_.ok()) return error_;
  return std::nullopt;
}

absl::StatusOr<std::optional<TrainingPipeline::Prepared>> TrainingPipeline::UnpackNext(
    absl::Duration timeout) {
  std::optional<hanabi_sad::SampleEpisodesResponse> response = sampled_.Pop(timeout);
  if (!response.has_value()) {
    absl::MutexLock lock(&mu_);
    if (!error_.ok()) return error_;
    return std::nullopt;
  }
  const absl::Time start = absl::Now();
  const double cpu = CpuSeconds(CLOCK_PROCESS_CPUTIME_ID);
  absl::StatusOr<Prepared> prepared = Prepare(*response, Split::kIntraOpThreads);
  next_unpack_cpu_s_ += CpuSeconds(CLOCK_PROCESS_CPUTIME_ID) - cpu;
  if (!prepared.ok()) {
    Failed(prepared.status());
    absl::MutexLock lock(&mu_);
    return error_;
  }
  prepared->unpack_s = absl::ToDoubleSeconds(absl::Now() - start);
  return std::optional<Prepared>(*std::move(prepared));
}

void TrainingPipeline::Failed(absl::Status error) {
  absl::MutexLock lock(&mu_);
  if (error_.ok()) error_ = std::move(error);
}

void TrainingPipeline::Refused(absl::string_view what, const grpc::Status& status) {
  absl::MutexLock lock(&mu_);
  if (!error_.ok()) return;
  error_ = absl::FailedPreconditionError(
      absl::StrCat("the replay server refuses this learner's ", what,
                   " (retrying cannot mend it): ", status.error_message()));
}

void TrainingPipeline::Update(std::vector<uint64_t> keys, std::vector<double> priorities) {
  // Never blocks the training step: a full queue means the replay server does not take the
  // updates (gone, or stuck), and training on the batches already prepared should not wait for
  // it. Those priorities are dropped: the replay keeps the older ones.
  if (updates_.Push({std::move(keys), std::move(priorities)}, absl::ZeroDuration())) return;
  const absl::Time now = absl::Now();
  absl::MutexLock lock(&mu_);
  ++dropped_updates_;
  if (now >= next_drop_warning_) {
    spdlog::warn("the replay server does not take priority updates; {} dropped so far",
                 dropped_updates_);
    next_drop_warning_ = now + absl::Seconds(30);
  }
}

hanabi_sad::ReplayStats TrainingPipeline::replay_stats() const {
  absl::MutexLock lock(&mu_);
  return replay_stats_;
}

bool TrainingPipeline::SetSampleContext(grpc::ClientContext* context) {
  absl::MutexLock lock(&mu_);
  sample_context_ = context;
  return cancelled_;
}

void TrainingPipeline::Sample() {
  absl::Duration backoff = absl::Milliseconds(200);
  while (true) {
    grpc::ClientContext context;
    if (SetSampleContext(&context)) break;
    hanabi_sad::SampleEpisodesRequest request;
    request.set_batch_size(config_.learner().batch_size());
    auto reader = replay_->SampleEpisodes(&context, request);
    hanabi_sad::SampleEpisodesResponse response;
    bool got = false;
    while (reader->Read(&response)) {
      got = true;
      if (!sampled_.Push(std::move(response))) break;
      response = {};
    }
    const grpc::Status status = reader->Finish();
    if (SetSampleContext(nullptr)) break;
    if (IsPermanentRefusal(status)) {  // a revoked or rotated token: retrying cannot mend it
      Refused("sampling", status);
      break;
    }
    if (got) backoff = absl::Milliseconds(200);
    spdlog::warn("sample stream ended ({}); reconnecting in {}", status.error_message(),
                 absl::FormatDuration(backoff));
    absl::SleepFor(backoff);
    backoff = std::min(backoff * 2, absl::Seconds(10));
  }
  absl::MutexLock lock(&mu_);
  cpu_.sampler_s = CpuSeconds(CLOCK_THREAD_CPUTIME_ID);
}

absl::StatusOr<TrainingPipeline::Prepared> TrainingPipeline::Prepare(
    const hanabi_sad::SampleEpisodesResponse& response, Split split) {
  std::vector<const hanabi_sad::Episode*> episodes;
  std::vector<uint64_t> keys;
  std::vector<double> probabilities;
  double versions = 0;
  for (const auto& s : response.episodes()) {
    episodes.push_back(&s.episode());
    keys.push_back(s.key());
    probabilities.push_back(s.probability());
    versions += s.episode().weights_version();
  }
  ASSIGN_OR_RETURN(TrainingBatch batch, MakeTrainingBatch(*env_, shape_, episodes, keys,
                                                          probabilities, response.replay_size(),
                                                          config_.replay().beta(), &pool_, split));
  const double mean_version = episodes.empty() ? 0 : versions / episodes.size();
  return Prepared{std::move(batch), response.replay_size(), mean_version};
}

void TrainingPipeline::Unpack() {
  while (auto response = sampled_.Pop()) {
    absl::StatusOr<Prepared> prepared = Prepare(*response, Split::kCallingThread);
    if (!prepared.ok()) {
      Failed(prepared.status());
      break;
    }
    if (!prepared_.Push(*std::move(prepared))) break;
  }
  prepared_.Close();
  absl::MutexLock lock(&mu_);
  cpu_.unpacker_s = CpuSeconds(CLOCK_THREAD_CPUTIME_ID);
}

void TrainingPipeline::SendUpdates() {
  absl::Time next_stats = absl::Now();
  int64_t dropped = 0;
  while (true) {
    // Waits at most a stats period, so the replay's stats are polled during the warm-up too,
    // when there is nothing to send.
    std::optional<PriorityUpdate> u = updates_.Pop(kReplayStatsEvery);
    if (!u.has_value() && updates_.closed()) break;  // closed and drained
    if (u.has_value() && !SendUpdate(*u)) ++dropped;
    // Here, so that the training thread never waits on this call (not while stopping: the
    // stats are no use then, and the replay may be gone).
    bool stopping;
    {
      absl::MutexLock lock(&mu_);
      stopping = drain_until_ != absl::InfiniteFuture();
    }
    if (!stopping && absl::Now() >= next_stats) {
      PollReplayStats();
      next_stats = absl::Now() + kReplayStatsEvery;
    }
  }
  if (dropped > 0) {
    spdlog::warn(
        "stopping: {} priority updates not sent within {} (the replay keeps the older "
        "priorities)",
        dropped, absl::FormatDuration(kStopDrain));
  }
  {
    absl::MutexLock lock(&mu_);
    cpu_.updater_s = CpuSeconds(CLOCK_THREAD_CPUTIME_ID);
  }
  updater_done_.Notify();
}

bool TrainingPipeline::SendUpdate(const PriorityUpdate& update) {
  // Stopping: what is queued goes within the drain time, the rest is dropped (the replay keeps
  // the older priorities; nothing is lost but a little sampling accuracy).
  absl::Time deadline = absl::Now() + absl::Seconds(10);
  {
    absl::MutexLock lock(&mu_);
    deadline = std::min(deadline, drain_until_);
  }
  if (absl::Now() >= deadline) return false;
  grpc::ClientContext context;
  context.set_deadline(absl::ToChronoTime(deadline));
  {
    absl::MutexLock lock(&mu_);
    update_context_ = &context;
  }
  hanabi_sad::UpdatePrioritiesRequest request;
  for (size_t i = 0; i < update.keys.size(); ++i) {
    request.add_keys(update.keys[i]);
    request.add_priorities(update.priorities[i]);
  }
  hanabi_sad::UpdatePrioritiesResponse response;
  const grpc::Status s = replay_->UpdatePriorities(&context, request, &response);
  {
    absl::MutexLock lock(&mu_);
    update_context_ = nullptr;
  }
  if (IsPermanentRefusal(s)) Refused("priority updates", s);
  if (!s.ok()) spdlog::warn("priority update failed: {}", s.error_message());
  return true;
}

void TrainingPipeline::PollReplayStats() {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
  hanabi_sad::GetStatsResponse response;
  if (!replay_->GetStats(&context, {}, &response).ok()) return;
  absl::MutexLock lock(&mu_);
  replay_stats_ = std::move(*response.mutable_stats());
}

}  // namespace hanabi::learner
