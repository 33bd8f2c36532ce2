// The learner's gRPC service (proto/learner_service.proto): the newest published weights for
// the actors, in chunks, the run config, the status, and leases on the run's actor slots.
// Publish() is called by the training loop (every 10 updates by default); the RPCs run on
// gRPC's threads, each checking the caller's token (common/grpc_security.h). Thread-safe.
#ifndef HANABI_SAD_LEARNER_LEARNER_SERVICE_H_
#define HANABI_SAD_LEARNER_LEARNER_SERVICE_H_

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/model/r2d2_net.h"
#include "common/rpc/grpc_security.h"
#include "proto/learner_service.grpc.pb.h"

namespace hanabi::learner {

class LearnerServiceImpl final : public hanabi_sad::LearnerService::Service {
 public:
  // Weights go out in chunks of about `max_chunk_bytes`. `security` (which must outlive the
  // service) checks every call's token.
  LearnerServiceImpl(const hanabi_sad::RunConfig& config, int64_t max_chunk_bytes,
                     const Security* security);

  // Makes the network's current weights, after `updates` updates, the newest: their version is
  // `updates`, so versions go on rising when a learner resumes from its newest checkpoint, and
  // the incarnation (random, new in every process) tells actors that a learner restarted. The
  // export happens here, on the caller's thread; serving then only shares the chunks.
  void Publish(R2d2Net& net, int64_t updates);
  // The newest version; -1 before the first Publish.
  int64_t version() const;
  uint64_t incarnation() const { return incarnation_; }

  // The training loop's latest figures; GetStatus adds the weights version, uptime, the actors
  // that asked for weights (with when they last did and the steps/s they reported) and their
  // summed steps/s.
  void UpdateStatus(const hanabi_sad::LearnerStatus& status);
  // For a learner resumed from a checkpoint: for the first half of actor.lease_s only renewals
  // get slots (RESOURCE_EXHAUSTED for new actors), so the run's actors, which renew every
  // lease_s / 4, get their old slots back before a newcomer could take one of them.
  void HoldSlotsForRenewals();

  // The latest finished evaluation, kept across UpdateStatus calls.
  void SetEvaluation(const hanabi_sad::Evaluation& evaluation);
  hanabi_sad::LearnerStatus Status() const;

  grpc::Status GetWeights(grpc::ServerContext* context,
                          const hanabi_sad::GetWeightsRequest* request,
                          grpc::ServerWriter<hanabi_sad::WeightsChunk>* writer) override;
  grpc::Status GetConfig(grpc::ServerContext* context, const hanabi_sad::GetConfigRequest* request,
                         hanabi_sad::GetConfigResponse* response) override;
  grpc::Status GetStatus(grpc::ServerContext* context, const hanabi_sad::GetStatusRequest* request,
                         hanabi_sad::GetStatusResponse* response) override;
  grpc::Status RegisterActor(grpc::ServerContext* context,
                             const hanabi_sad::RegisterActorRequest* request,
                             hanabi_sad::RegisterActorResponse* response) override;

  // Who may call each method (common/rpc/grpc_security.h): the server's credentials refuse
  // other roles before a request is read, and each handler checks again.
  static const MethodRoles& Roles();

  // An actor's record (the status's list) is forgotten after this long without a request, and
  // at most this many are kept (the oldest goes first), so no client grows the map unbounded.
  static constexpr absl::Duration kForgetActor = absl::Minutes(10);
  static constexpr size_t kMaxActors = 10000;

 private:
  using Chunks = std::vector<hanabi_sad::WeightsChunk>;
  struct ActorRecord {
    absl::Time seen;
    double steps_per_s = 0;
    int64_t weights_version = -1;
  };
  struct Lease {
    std::string actor_id;  // for messages and the status
    std::string token;     // what renewals must present
    absl::Time expires;
  };
  // Records that `actor_id` called now, forgetting stale records.
  ActorRecord& Seen(const std::string& actor_id, absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void ExpireLeases(absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Security::Authorize with the roles Roles() gives `method`.
  grpc::Status Authorize(const grpc::ServerContext& context, absl::string_view method) const;

  const hanabi_sad::RunConfig config_;
  const int64_t max_chunk_bytes_;
  const Security* const security_;
  const uint64_t incarnation_;
  mutable absl::Mutex mu_;
  int64_t version_ ABSL_GUARDED_BY(mu_) = -1;
  std::shared_ptr<const Chunks> chunks_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, ActorRecord> actors_ ABSL_GUARDED_BY(mu_);
  // Slot index -> its lease; a slot without an entry is free.
  std::map<int, Lease> leases_ ABSL_GUARDED_BY(mu_);
  absl::Time renewals_only_until_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  hanabi_sad::LearnerStatus status_ ABSL_GUARDED_BY(mu_);
  std::optional<hanabi_sad::Evaluation> evaluation_ ABSL_GUARDED_BY(mu_);
  const absl::Time start_ = absl::Now();
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_LEARNER_SERVICE_H_
