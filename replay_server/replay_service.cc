#include "replay_server/replay_service.h"

#include <algorithm>
#include <memory>
#include <utility>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "common/base/open_files.h"
#include "common/rpc/grpc_support.h"
#include "common/wire/episode_validator.h"
#include "spdlog/spdlog.h"

namespace hanabi::replay {
namespace {

// A store that cannot log or sync an insert: the stream ends unacknowledged (UNAVAILABLE) and
// the actor resends after reconnecting. Logged here, where the store's failure is handled.
grpc::Status StoreWriteFailed(const absl::Status& s) {
  spdlog::error("{}; ending an insert stream unacknowledged", std::string(s.message()));
  return grpc::Status(grpc::StatusCode::UNAVAILABLE, std::string(s.message()));
}

const grpc::Status kShuttingDown(grpc::StatusCode::CANCELLED, "the replay server is shutting down");
const grpc::Status kClientCancelled(grpc::StatusCode::CANCELLED, "client cancelled");

// How long one wait on the buffer (for a sampleable buffer, or for the rate limiter to admit an
// insert) lasts before the stream checks for cancellation and shutdown.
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

grpc::Status ReplayServiceImpl::CheckCaller(const grpc::ServerContext& context,
                                            absl::string_view method) const {
  return security_->CheckCaller(context, Roles(), hanabi_sad::ReplayService::service_full_name(),
                                method);
}

int64_t ReplayServiceImpl::InsertStreamQuota(const hanabi_sad::ReplayConfig& replay) {
  if (replay.max_insert_streams() > 0) return replay.max_insert_streams();
  // Each stream is a connection's worth of descriptors at most; half the limit leaves the rest
  // to the files, the sample streams and the health checks.
  return std::clamp<int64_t>(OpenFileLimit() / 2, 64, 16384);
}

ReplayServiceImpl::ReplayServiceImpl(const hanabi_sad::RunConfig& config, const GameShape& shape,
                                     ReplayBuffer* buffer, const Security* security,
                                     ReplayStore* store)
    : config_(config),
      shape_(shape),
      buffer_(buffer),
      security_(security),
      store_(store),
      insert_quota_(InsertStreamQuota(config.replay())) {}

hanabi_sad::ReplayStats ReplayServiceImpl::Stats() const {
  hanabi_sad::ReplayStats stats = buffer_->Stats();
  if (store_ != nullptr) store_->AddStats(&stats);
  absl::MutexLock lock(&streams_mu_);
  stats.set_insert_streams(open_[static_cast<int>(StreamKind::kInsert)]);
  stats.set_sample_streams(open_[static_cast<int>(StreamKind::kSample)]);
  return stats;
}

void ReplayServiceImpl::BeginShutdown() {
  absl::MutexLock lock(&streams_mu_);
  shutting_down_ = true;
  for (const auto& [context, kind] : streams_) context->TryCancel();
}

grpc::Status ReplayServiceImpl::Track(grpc::ServerContext* context, StreamKind kind) {
  const bool insert = kind == StreamKind::kInsert;
  const int64_t quota = insert ? insert_quota_ : config_.replay().max_sample_streams();
  absl::MutexLock lock(&streams_mu_);
  if (shutting_down_) return kShuttingDown;
  int& open = open_[static_cast<int>(kind)];
  if (open >= quota) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("the replay server has its ", quota, " ", insert ? "insert" : "sample",
                     " streams open (replay.", insert ? "max_insert_streams" : "max_sample_streams",
                     "); try again later"));
  }
  streams_[context] = kind;
  ++open;
  return grpc::Status::OK;
}

void ReplayServiceImpl::Untrack(grpc::ServerContext* context) {
  absl::MutexLock lock(&streams_mu_);
  if (auto it = streams_.find(context); it != streams_.end()) {
    --open_[static_cast<int>(it->second)];
    streams_.erase(it);
  }
}

grpc::Status ReplayServiceImpl::InsertEpisodes(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<hanabi_sad::InsertEpisodesResponse, hanabi_sad::InsertEpisodesRequest>*
        stream) {
  if (auto s = CheckCaller(*context, "InsertEpisodes"); !s.ok()) return s;
  if (auto s = Track(context, StreamKind::kInsert); !s.ok()) return s;
  absl::Cleanup untrack = [this, context] { Untrack(context); };
  hanabi_sad::InsertEpisodesRequest request;
  hanabi_sad::InsertEpisodesResponse response;
  while (!shutting_down_ && stream->Read(&request)) {
    response.Clear();
    uint64_t ticket = 0;  // the log's, of the request's last record
    for (hanabi_sad::Episode& episode : *request.mutable_episodes()) {
      if (auto s = InsertOne(*context, std::move(episode), response.add_results(), &ticket);
          !s.ok()) {
        return s;
      }
    }
    // Acknowledged only once logged and flushed (per replay.wal_sync_interval_ms): a group
    // commit, whose one fsync serves every stream waiting.
    if (store_ != nullptr && ticket > 0) {
      if (absl::Status s = store_->Sync(ticket); !s.ok()) return StoreWriteFailed(s);
    }
    if (!stream->Write(response)) break;  // the client went away
  }
  if (shutting_down_) return kShuttingDown;
  if (context->IsCancelled()) return kClientCancelled;
  return grpc::Status::OK;
}

grpc::Status ReplayServiceImpl::InsertOne(const grpc::ServerContext& context,
                                          hanabi_sad::Episode episode,
                                          hanabi_sad::InsertResult* result, uint64_t* ticket) {
  result->set_actor_id(episode.actor_id());
  result->set_incarnation(episode.incarnation());
  result->set_sequence(episode.sequence());
  std::string reason;
  if (absl::Status s = ValidateEpisode(episode, shape_, &reason); !s.ok()) {
    buffer_->RecordRejection(reason);
    result->set_error_code(static_cast<int>(s.code()));
    result->set_error(std::string(s.message()));
    return grpc::Status::OK;  // refused in its result; the stream goes on
  }
  // The rate limiter may hold the insert (and so this stream's acknowledgement) back; wait in
  // slices so a cancelled client or a shutdown is seen.
  auto stored = StoredEpisode::Compact(std::move(episode));
  absl::StatusOr<InsertOutcome> outcome;
  do {
    outcome = buffer_->Insert(stored, kWaitSlice);
  } while (outcome.status().code() == absl::StatusCode::kDeadlineExceeded && !shutting_down_ &&
           !context.IsCancelled());
  if (!outcome.ok()) {
    if (context.IsCancelled()) return kClientCancelled;
    // The buffer closes (CANCELLED) only when the server stops.
    if (shutting_down_ || outcome.status().code() == absl::StatusCode::kCancelled) {
      return kShuttingDown;
    }
    return ToGrpcStatus(outcome.status());
  }
  // Logged even when a duplicate: the first copy may be in the buffer unlogged, its log write
  // having failed (a full disk), and this acknowledgement promises it. The log's reader stores
  // a key once.
  if (store_ != nullptr) {
    auto logged = store_->Log(outcome->key, stored->rest.initial_priority(), *stored);
    if (!logged.ok()) return StoreWriteFailed(logged.status());
    *ticket = std::max(*ticket, *logged);
  }
  result->set_key(outcome->key);
  result->set_duplicate(outcome->duplicate);
  return grpc::Status::OK;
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
  if (auto s = Track(context, StreamKind::kSample); !s.ok()) return s;
  absl::Cleanup untrack = [this, context] { Untrack(context); };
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
