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

// GetWeights is a raw callback method: it writes chunks serialized once per version and
// encoding (shared by every pull: a ByteBuffer copy only takes references to its slices), so
// serving hundreds of actors costs no serialization or copy per pull.
using LearnerServiceBase = hanabi_sad::LearnerService::WithRawCallbackMethod_GetWeights<
    hanabi_sad::LearnerService::Service>;

// Serialized WeightsChunk messages of one version in one encoding.
using SerializedChunks = std::vector<grpc::ByteBuffer>;

// What a GetWeights call gets: a refusal, nothing newer (OK without chunks) or the chunks,
// and the newest version (the answer's trailing metadata, kNewestWeightsVersionMetadata).
struct WeightsAnswer {
  grpc::Status status;
  std::shared_ptr<const SerializedChunks> chunks;  // null: nothing to send
  int64_t newest_version = -1;
};

// Writes `answer` as a GetWeights stream: its chunks, then its status.
grpc::ServerWriteReactor<grpc::ByteBuffer>* WriteWeightsAnswer(WeightsAnswer answer);

class LearnerServiceImpl final : public LearnerServiceBase {
 public:
  // Weights go out in chunks of about `max_chunk_bytes`. `security` (which must outlive the
  // service) checks every call's token.
  LearnerServiceImpl(const hanabi_sad::RunConfig& config, int64_t max_chunk_bytes,
                     const Security* security);

  // Makes the network's current weights, after `updates` updates, the newest: their version is
  // `updates`, so versions go on rising when a learner resumes from its newest checkpoint, and
  // the incarnation (random, new in every process) tells actors that a learner restarted. The
  // export happens here, on the caller's thread; serving then only shares the chunks.
  // FAILED_PRECONDITION naming the tensor, and nothing published, when a value is not finite.
  absl::Status Publish(R2d2Net& net, int64_t updates);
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
  // The status; with `include_actors` the list of every actor seen (as long as the run has
  // actors: the dashboard's /status asks for it, GetStatus only when its request does).
  hanabi_sad::LearnerStatus Status(bool include_actors = true) const;

  grpc::ServerWriteReactor<grpc::ByteBuffer>* GetWeights(grpc::CallbackServerContext* context,
                                                         const grpc::ByteBuffer* request) override;
  // GetWeights without the transport: checks the caller and the request, records the actor,
  // and gives the newest version's chunks in the requested encoding (serialized on the first
  // pull that asks for it) unless the caller holds it already.
  WeightsAnswer AnswerWeights(const grpc::ServerContextBase& context,
                              const hanabi_sad::GetWeightsRequest& request);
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
  // One published version: its float32 tensors, and each encoding's chunks once serialized.
  struct Published {
    int64_t version = -1;
    std::vector<hanabi_sad::NamedTensor> tensors;
    absl::Mutex mu;
    std::map<int, std::shared_ptr<const SerializedChunks>> serialized ABSL_GUARDED_BY(mu);
  };
  // The chunks of `published` in `encoding`, serialized now if no pull asked for it before.
  absl::StatusOr<std::shared_ptr<const SerializedChunks>> Serialized(Published& published,
                                                                     hanabi_sad::DType encoding);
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
  ActorRecord& Seen(const std::string& actor_id, absl::Time now)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(actors_mu_);
  void ExpireLeases(absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // A renewal of slot `want` under `token`: OK when the slot is held under it or free;
  // FAILED_PRECONDITION when it is no slot of the run or another actor's.
  grpc::Status CheckRenewalLocked(int want, const std::string& token) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The lowest free slot into `index`; RESOURCE_EXHAUSTED when every slot is leased or, after
  // a resume, while the slots wait for their actors' renewals.
  grpc::Status FreeSlotLocked(absl::Time now, int* index) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Security::CheckCaller with the roles Roles() gives `method`.
  grpc::Status CheckCaller(const grpc::ServerContextBase& context, absl::string_view method) const;

  const hanabi_sad::RunConfig config_;
  const int64_t max_chunk_bytes_;
  const Security* const security_;
  const uint64_t incarnation_;
  mutable absl::Mutex mu_;
  int64_t version_ ABSL_GUARDED_BY(mu_) = -1;
  std::shared_ptr<Published> published_ ABSL_GUARDED_BY(mu_);
  int64_t weights_pulls_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t weights_bytes_served_ ABSL_GUARDED_BY(mu_) = 0;
  // The actors seen, under a lock of their own: every weights poll writes here, and a status
  // walking them must not hold back the pulls and the lease renewals.
  mutable absl::Mutex actors_mu_;
  std::map<std::string, ActorRecord> actors_ ABSL_GUARDED_BY(actors_mu_);
  // Slot index -> its lease; a slot without an entry is free.
  std::map<int, Lease> leases_ ABSL_GUARDED_BY(mu_);
  absl::Time renewals_only_until_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  hanabi_sad::LearnerStatus status_ ABSL_GUARDED_BY(mu_);
  std::optional<hanabi_sad::Evaluation> evaluation_ ABSL_GUARDED_BY(mu_);
  const absl::Time start_ = absl::Now();
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_LEARNER_SERVICE_H_
