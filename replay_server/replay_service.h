// The gRPC ReplayService (proto/replay_service.proto) over a ReplayBuffer: validates incoming
// episodes against the run's game, streams sampled batches, applies priority updates.
// Thread-safe: gRPC calls it from its own threads.
//
// Who may do what (tokens, common/grpc_security.h): actors and the learner insert; only the
// learner samples and updates priorities; anyone with a token reads stats and the config.
// Limits against a hostile or broken client: batches of at most replay.max_sample_batch
// episodes and replay.max_message_bytes; at most replay.max_insert_streams open insert streams
// and, apart from them, replay.max_sample_streams sample streams (RESOURCE_EXHAUSTED beyond),
// so actors can never lock the learner out; priorities finite and within [0, kMaxPriority].
#ifndef HANABI_SAD_REPLAY_SERVER_REPLAY_SERVICE_H_
#define HANABI_SAD_REPLAY_SERVER_REPLAY_SERVICE_H_

#include <atomic>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/synchronization/mutex.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/episode_validator.h"
#include "common/wire/run_config.h"
#include "proto/replay_service.grpc.pb.h"
#include "replay_server/storage/replay_buffer.h"
#include "replay_server/storage/replay_store.h"

namespace hanabi::replay {

class ReplayServiceImpl final : public hanabi_sad::ReplayService::Service {
 public:
  // `buffer`, `security` and `store` (null: no store) must outlive the service. With a store,
  // each episode is logged to it when stored and a request's acknowledgement waits for its
  // Sync(); a store that fails ends the stream with UNAVAILABLE, so the actor resends.
  ReplayServiceImpl(const hanabi_sad::RunConfig& config, const GameShape& shape,
                    ReplayBuffer* buffer, const Security* security, ReplayStore* store);

  // The largest priority accepted, at insert and in updates (common/wire/episode_validator.h).
  static constexpr double kMaxPriority = hanabi::kMaxPriority;

  // Who may call each method (common/rpc/grpc_security.h): the server's credentials refuse
  // other roles before a request is read, and each handler checks again.
  static const MethodRoles& Roles();

  grpc::Status InsertEpisodes(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<hanabi_sad::InsertEpisodesResponse,
                               hanabi_sad::InsertEpisodesRequest>* stream) override;
  grpc::Status SampleEpisodes(
      grpc::ServerContext* context, const hanabi_sad::SampleEpisodesRequest* request,
      grpc::ServerWriter<hanabi_sad::SampleEpisodesResponse>* writer) override;
  grpc::Status UpdatePriorities(grpc::ServerContext* context,
                                const hanabi_sad::UpdatePrioritiesRequest* request,
                                hanabi_sad::UpdatePrioritiesResponse* response) override;
  grpc::Status GetStats(grpc::ServerContext* context, const hanabi_sad::GetStatsRequest* request,
                        hanabi_sad::GetStatsResponse* response) override;
  grpc::Status GetConfig(grpc::ServerContext* context, const hanabi_sad::GetConfigRequest* request,
                         hanabi_sad::GetConfigResponse* response) override;

  // The buffer's stats with the store's (the log on disk, failed checkpoints) and the open
  // streams: what GetStats answers and the server's stats line shows.
  hanabi_sad::ReplayStats Stats() const;

  // The most insert streams open at once: replay.max_insert_streams, or when 0 half the
  // process's open-file limit (raised at start), within [64, 16384].
  static int64_t InsertStreamQuota(const hanabi_sad::ReplayConfig& replay);

  // From now on open streams end with CANCELLED (woken at once, also from a blocking read)
  // and new calls are refused.
  void BeginShutdown();

 private:
  enum class StreamKind { kInsert, kSample };
  // Registers a streaming call so BeginShutdown can cancel it: CANCELLED when shutting down,
  // RESOURCE_EXHAUSTED when the kind's quota (replay.max_insert_streams,
  // replay.max_sample_streams) is open.
  grpc::Status Track(grpc::ServerContext* context, StreamKind kind);
  void Untrack(grpc::ServerContext* context);
  // Security::CheckCaller with the roles Roles() gives `method`.
  grpc::Status CheckCaller(const grpc::ServerContext& context, absl::string_view method) const;
  // Validates one episode of an insert stream and stores it (waiting while the rate limiter
  // holds inserts back), and logs it when there is a store; its outcome goes in `result`. An
  // episode refused by validation is OK with the error in `result`; a status that is not OK
  // ends the stream (cancelled, shutting down, a store that failed).
  // `ticket` receives the largest of its and the episode's log ticket (ReplayStore::Log).
  grpc::Status InsertOne(const grpc::ServerContext& context, hanabi_sad::Episode episode,
                         hanabi_sad::InsertResult* result, uint64_t* ticket);
  // INVALID_ARGUMENT for a batch size the buffer or the rate limiter cannot serve.
  grpc::Status CheckSampleRequest(const hanabi_sad::SampleEpisodesRequest& request) const;
  // The sampled episodes into `response`; RESOURCE_EXHAUSTED once they pass
  // replay.max_message_bytes.
  grpc::Status FillBatch(const std::vector<SampledEpisode>& batch,
                         hanabi_sad::SampleEpisodesResponse* response) const;

  const hanabi_sad::RunConfig config_;
  const GameShape shape_;
  ReplayBuffer* buffer_;
  const Security* const security_;
  ReplayStore* const store_;
  const int64_t insert_quota_;
  std::atomic<bool> shutting_down_{false};
  mutable absl::Mutex streams_mu_;
  absl::flat_hash_map<grpc::ServerContext*, StreamKind> streams_ ABSL_GUARDED_BY(streams_mu_);
  int open_[2] ABSL_GUARDED_BY(streams_mu_) = {0, 0};  // by StreamKind
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_REPLAY_SERVICE_H_
