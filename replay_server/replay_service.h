// The gRPC ReplayService (proto/replay_service.proto) over a ReplayBuffer: validates incoming
// episodes against the run's game (the insert streams, insert_streams.h, callback reactors that
// hold no thread each), streams sampled batches, applies priority updates.
// Thread-safe: gRPC calls it from its own threads.
//
// Who may do what (tokens, common/grpc_security.h): actors and the learner insert; only the
// learner samples and updates priorities; anyone with a token reads stats and the config.
// Limits against a hostile or broken client: batches of at most replay.max_sample_batch
// episodes and replay.max_message_bytes; the insert streams' quotas (insert_streams.h) and,
// apart from them, replay.max_sample_streams sample streams (RESOURCE_EXHAUSTED beyond), so
// actors can never lock the learner out; priorities finite and within [0, kMaxPriority].
#ifndef HANABI_SAD_REPLAY_SERVER_REPLAY_SERVICE_H_
#define HANABI_SAD_REPLAY_SERVER_REPLAY_SERVICE_H_

#include <atomic>
#include <memory>
#include <vector>

#include "absl/container/flat_hash_set.h"
#include "absl/synchronization/mutex.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/episode_validator.h"
#include "common/wire/run_config.h"
#include "proto/replay_service.grpc.pb.h"
#include "replay_server/insert_streams.h"
#include "replay_server/storage/replay_buffer.h"
#include "replay_server/storage/replay_store.h"

namespace hanabi::replay {

// InsertEpisodes is a callback method (InsertStreams); the others are synchronous.
using ReplayServiceBase =
    hanabi_sad::ReplayService::WithCallbackMethod_InsertEpisodes<hanabi_sad::ReplayService::Service>;

class ReplayServiceImpl final : public ReplayServiceBase {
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

  grpc::ServerBidiReactor<hanabi_sad::InsertEpisodesRequest, hanabi_sad::InsertEpisodesResponse>*
  InsertEpisodes(grpc::CallbackServerContext* context) override;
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

  // From now on open streams end with CANCELLED (woken at once, also from a blocking read)
  // and new calls are refused.
  void BeginShutdown();

 private:
  // Registers a sample stream so BeginShutdown can cancel it: CANCELLED when shutting down,
  // RESOURCE_EXHAUSTED when replay.max_sample_streams are open.
  grpc::Status TrackSampler(grpc::ServerContext* context);
  void UntrackSampler(grpc::ServerContext* context);
  // Security::CheckCaller with the roles Roles() gives `method`.
  grpc::Status CheckCaller(const grpc::ServerContextBase& context, absl::string_view method) const;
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
  std::atomic<bool> shutting_down_{false};
  mutable absl::Mutex samplers_mu_;
  absl::flat_hash_set<grpc::ServerContext*> samplers_ ABSL_GUARDED_BY(samplers_mu_);
  std::unique_ptr<InsertStreams> inserts_;
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_REPLAY_SERVICE_H_
