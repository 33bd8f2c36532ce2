// The learner's gRPC service (proto/learner_service.proto): the newest published weights for
// the actors, in chunks, and the run config. Publish() is called by the training loop (every
// 10 updates by default); the RPCs run on gRPC's threads. Thread-safe.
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
#include "common/r2d2_net.h"
#include "proto/learner_service.grpc.pb.h"

namespace hanabi::learner {

class LearnerServiceImpl final : public hanabi_sad::LearnerService::Service {
 public:
  // Weights go out in chunks of about `max_chunk_bytes`.
  LearnerServiceImpl(const hanabi_sad::RunConfig& config, int64_t max_chunk_bytes);

  // Makes the network's current weights, after `updates` updates, the newest version (versions
  // start at 0, +1 each call). The export happens here, on the caller's thread; serving then
  // only shares the chunks.
  int64_t Publish(R2d2Net& net, int64_t updates);
  int64_t version() const;

  // The training loop's latest figures; GetStatus adds the weights version, uptime, the actors
  // that asked for weights (with when they last did and the steps/s they reported) and their
  // summed steps/s.
  void UpdateStatus(const hanabi_sad::LearnerStatus& status);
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

 private:
  using Chunks = std::vector<hanabi_sad::WeightsChunk>;
  struct ActorRecord {
    absl::Time seen;
    double steps_per_s = 0;
  };
  const hanabi_sad::RunConfig config_;
  const int64_t max_chunk_bytes_;
  mutable absl::Mutex mu_;
  int64_t version_ ABSL_GUARDED_BY(mu_) = -1;
  std::shared_ptr<const Chunks> chunks_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, ActorRecord> actors_ ABSL_GUARDED_BY(mu_);
  hanabi_sad::LearnerStatus status_ ABSL_GUARDED_BY(mu_);
  std::optional<hanabi_sad::Evaluation> evaluation_ ABSL_GUARDED_BY(mu_);
  const absl::Time start_ = absl::Now();
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_LEARNER_SERVICE_H_
