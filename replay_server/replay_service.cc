#include "replay_server/replay_service.h"

#include <algorithm>
#include <memory>
#include <utility>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "common/rpc/grpc_support.h"
#include "common/wire/episode_validator.h"
#include "spdlog/spdlog.h"

namespace hanabi::replay {
namespace {

const grpc::Status kShuttingDown(grpc::StatusCode::CANCELLED, "the replay server is shutting down");
const grpc::Status kClientCancelled(grpc::StatusCode::CANCELLED, "client cancelled");

// How long one wait on the buffer for a sampleable batch lasts before the stream checks for
// cancellation and shutdown.
constexpr absl::Duration kWaitSlice = absl::Milliseconds(200);

}  // namespace

const MethodRoles& ReplayServiceImpl::Roles() {
  static const MethodRoles* const roles =
      new MethodRoles(RolesOfMethods(hanabi_sad::ReplayService::service_full_name(),
                                     {{"InsertEpisodes", {Role::kActor, Role::kLearner}},
                                      {"SampleEpisodes", {Role::kLearner}},
                                      {"UpdatePriorities", {Role::kLearner}},
                                      {"GetStats", kAnyRole},
                                      {"GetConfig", kAnyRole}}));
  return *roles;
}

grpc::Status ReplayServiceImpl::CheckCaller(const grpc::ServerContextBase& context,
                                            absl::string_view method) const {
  return security_->CheckCaller(context, Roles(), hanabi_sad::ReplayService::service_full_name(),
                                method);
}

ReplayServiceImpl::ReplayServiceImpl(const hanabi_sad::RunConfig& config, const GameShape& shape,
                                     ReplayBuffer* buffer, const Security* security,
                                     ReplayStore* store)
    : config_(config),
      shape_(shape),
      buffer_(buffer),
      security_(security),
      store_(store),
      inserts_(std::make_unique<InsertStreams>(
          config, shape, buffer, store, [this](const grpc::ServerContextBase& context) {
            return CheckCaller(context, "InsertEpisodes");
          })) {}

hanabi_sad::ReplayStats ReplayServiceImpl::Stats() const {
  hanabi_sad::ReplayStats stats = buffer_->Stats();
  if (store_ != nullptr) store_->AddStats(&stats);
  const InsertStreams::Stats inserts = inserts_->stats();
  stats.set_insert_streams(inserts.open);
  stats.set_insert_streams_idled(inserts.idled);
  stats.set_insert_streams_replaced(inserts.replaced);
  absl::MutexLock lock(&samplers_mu_);
  stats.set_sample_streams(static_cast<int64_t>(samplers_.size()));
  return stats;
}

void ReplayServiceImpl::BeginShutdown() {
  inserts_->BeginShutdown();
  {
    absl::MutexLock lock(&samplers_mu_);
    shutting_down_ = true;
    for (grpc::ServerContext* context : samplers_) context->TryCancel();
  }
  // The insert streams' statuses go out before the server closes its transports (a stream in
  // the middle of a request finishes once done with it: within a wait slice).
  inserts_->AwaitEnded(absl::Now() + absl::Seconds(2));
}

grpc::Status ReplayServiceImpl::TrackSampler(grpc::ServerContext* context) {
  const int quota = config_.replay().max_sample_streams();
  absl::MutexLock lock(&samplers_mu_);
  if (shutting_down_) return kShuttingDown;
  if (static_cast<int>(samplers_.size()) >= quota) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        absl::StrCat("the replay server has its ", quota,
                                     " sample streams open (replay.max_sample_streams); try "
                                     "again later"));
  }
  samplers_.insert(context);
  return grpc::Status::OK;
}

void ReplayServiceImpl::UntrackSampler(grpc::ServerContext* context) {
  absl::MutexLock lock(&samplers_mu_);
  samplers_.erase(context);
}

grpc::ServerBidiReactor<hanabi_sad::InsertEpisodesRequest, hanabi_sad::InsertEpisodesResponse>*
ReplayServiceImpl::InsertEpisodes(grpc::CallbackServerContext* context) {
  return inserts_->Start(context);
}

grpc::Status ReplayServiceImpl::CheckSampleRequest(
    const hanabi_sad::SampleEpisodesRequest& request) const {
  const hanabi_sad::ReplayConfig& replay = config_.replay();
  if (request.batch_size() < 1) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "batch_size must be at least 1");
  }
  if (request.batch_size() > replay.capacity()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("batch_size ", request.batch_size(),
                                     " exceeds the replay capacity ", replay.capacity()));
  }
  if (request.batch_size() > replay.max_sample_batch()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("batch_size ", request.batch_size(), " exceeds ",
                                     replay.max_sample_batch(), " (replay.max_sample_batch)"));
  }
  // The rate limiter's rule: a batch larger than the band could wait for inserts that wait
  // for it (a deadlock), so it is refused rather than served never.
  if (replay.samples_per_insert() > 0 &&
      request.batch_size() + replay.samples_per_insert() > replay.samples_per_insert_tolerance()) {
    return grpc::Status(
        grpc::StatusCode::INVALID_ARGUMENT,
        absl::StrCat("batch_size ", request.batch_size(), " with replay.samples_per_insert ",
                     replay.samples_per_insert(), " needs replay.samples_per_insert_tolerance >= ",
                     request.batch_size() + replay.samples_per_insert(), " (it is ",
                     replay.samples_per_insert_tolerance(),
                     "): such a batch and the next insert would each wait for the other"));
  }
  return grpc::Status::OK;
}

grpc::Status ReplayServiceImpl::SampleEpisodes(
    grpc::ServerContext* context, const hanabi_sad::SampleEpisodesRequest* request,
    grpc::ServerWriter<hanabi_sad::SampleEpisodesResponse>* writer) {
  if (auto s = CheckCaller(*context, "SampleEpisodes"); !s.ok()) return s;
  if (auto s = CheckSampleRequest(*request); !s.ok()) return s;
  if (auto s = TrackSampler(context); !s.ok()) return s;
  absl::Cleanup untrack = [this, context] { UntrackSampler(context); };
  int64_t sent = 0;
  hanabi_sad::SampleEpisodesResponse response;
  while (request->max_batches() == 0 || sent < request->max_batches()) {
    if (shutting_down_) return kShuttingDown;
    if (context->IsCancelled()) return kClientCancelled;
    int64_t size = 0;
    auto batch = buffer_->Sample(request->batch_size(), kWaitSlice, &size);
    if (batch.status().code() == absl::StatusCode::kDeadlineExceeded) continue;
    if (batch.status().code() == absl::StatusCode::kCancelled) return kShuttingDown;
    if (!batch.ok()) return ToGrpcStatus(batch.status());
    response.Clear();
    response.set_replay_size(size);
    if (auto s = FillBatch(*batch, &response); !s.ok()) return s;
    if (!writer->Write(response)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    ++sent;
  }
  return grpc::Status::OK;
}

grpc::Status ReplayServiceImpl::FillBatch(const std::vector<SampledEpisode>& batch,
                                          hanabi_sad::SampleEpisodesResponse* response) const {
  // The episodes are shared and immutable: copying them happens outside the buffer's lock.
  // Bounded by bytes as it is built: a batch over the message limit would only fail in gRPC
  // after being built whole.
  const int64_t limit = config_.replay().max_message_bytes();
  size_t bytes = 0;
  for (const SampledEpisode& s : batch) {
    hanabi_sad::SampledEpisode* out = response->add_episodes();
    out->set_key(s.key);
    out->set_probability(s.probability);
    s.episode->Expand(out->mutable_episode());
    bytes += out->ByteSizeLong() + 8;  // with the field's tag and length
    if (bytes > static_cast<size_t>(limit)) {
      return grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("a batch of ", batch.size(), " episodes is over ", limit,
                       " bytes (replay.max_message_bytes); ask for smaller batches"));
    }
  }
  return grpc::Status::OK;
}

grpc::Status ReplayServiceImpl::UpdatePriorities(grpc::ServerContext* context,
                                                 const hanabi_sad::UpdatePrioritiesRequest* request,
                                                 hanabi_sad::UpdatePrioritiesResponse* response) {
  if (auto s = CheckCaller(*context, "UpdatePriorities"); !s.ok()) return s;
  if (shutting_down_) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "shutting down");
  for (int i = 0; i < request->priorities_size(); ++i) {
    if (request->priorities(i) > kMaxPriority) {  // NaN and < 0: the buffer refuses them
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          absl::StrCat("priority ", request->priorities(i), " of key ",
                                       i < request->keys_size() ? request->keys(i) : 0, " exceeds ",
                                       kMaxPriority, "; nothing was updated"));
    }
  }
  int64_t updated = 0;
  int64_t ignored = 0;
  const absl::Status s =
      buffer_->UpdatePriorities(request->keys(), request->priorities(), &updated, &ignored);
  if (!s.ok()) return ToGrpcStatus(s);
  response->set_updated(updated);
  response->set_ignored_evicted(ignored);
  return grpc::Status::OK;
}

grpc::Status ReplayServiceImpl::GetStats(grpc::ServerContext* context,
                                         const hanabi_sad::GetStatsRequest*,
                                         hanabi_sad::GetStatsResponse* response) {
  if (auto s = CheckCaller(*context, "GetStats"); !s.ok()) return s;
  *response->mutable_stats() = Stats();
  return grpc::Status::OK;
}

grpc::Status ReplayServiceImpl::GetConfig(grpc::ServerContext* context,
                                          const hanabi_sad::GetConfigRequest*,
                                          hanabi_sad::GetConfigResponse* response) {
  if (auto s = CheckCaller(*context, "GetConfig"); !s.ok()) return s;
  *response->mutable_config() = config_;
  return grpc::Status::OK;
}

}  // namespace hanabi::replay
