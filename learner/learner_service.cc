#include "learner/learner_service.h"

#include "common/model_weights.h"

namespace hanabi::learner {
namespace {

// An actor counts towards the run's steps/s while its last weights request is this recent
// (actors ask every actor.weights_poll_s, 1 s by default).
constexpr absl::Duration kActiveActor = absl::Seconds(30);

}  // namespace

LearnerServiceImpl::LearnerServiceImpl(const hanabi_sad::RunConfig& config, int64_t max_chunk_bytes)
    : config_(config), max_chunk_bytes_(max_chunk_bytes) {}

int64_t LearnerServiceImpl::Publish(R2d2Net& net, int64_t updates) {
  std::vector<hanabi_sad::NamedTensor> weights = ExportWeights(net);
  absl::MutexLock lock(&mu_);
  ++version_;
  chunks_ = std::make_shared<const Chunks>(
      ChunkWeights(version_, updates, std::move(weights), max_chunk_bytes_));
  return version_;
}

int64_t LearnerServiceImpl::version() const {
  absl::MutexLock lock(&mu_);
  return version_;
}

grpc::Status LearnerServiceImpl::GetWeights(grpc::ServerContext* context,
                                            const hanabi_sad::GetWeightsRequest* request,
                                            grpc::ServerWriter<hanabi_sad::WeightsChunk>* writer) {
  std::shared_ptr<const Chunks> chunks;
  {
    absl::MutexLock lock(&mu_);
    if (!request->actor_id().empty()) {
      actors_[request->actor_id()] = {absl::Now(), request->steps_per_s()};
    }
    if (chunks_ == nullptr || request->have_version() >= version_) return grpc::Status::OK;
    chunks = chunks_;  // shared: writing happens outside the lock
  }
  for (const hanabi_sad::WeightsChunk& chunk : *chunks) {
    if (context->IsCancelled() || !writer->Write(chunk)) {
      return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
    }
  }
  return grpc::Status::OK;
}

grpc::Status LearnerServiceImpl::GetConfig(grpc::ServerContext*,
                                           const hanabi_sad::GetConfigRequest*,
                                           hanabi_sad::GetConfigResponse* response) {
  *response->mutable_config() = config_;
  return grpc::Status::OK;
}

void LearnerServiceImpl::UpdateStatus(const hanabi_sad::LearnerStatus& status) {
  absl::MutexLock lock(&mu_);
  status_ = status;
}

void LearnerServiceImpl::SetEvaluation(const hanabi_sad::Evaluation& evaluation) {
  absl::MutexLock lock(&mu_);
  evaluation_ = evaluation;
}

hanabi_sad::LearnerStatus LearnerServiceImpl::Status() const {
  const absl::Time now = absl::Now();
  absl::MutexLock lock(&mu_);
  hanabi_sad::LearnerStatus status = status_;
  status.set_weights_version(version_);
  status.set_uptime_s(absl::ToDoubleSeconds(now - start_));
  if (evaluation_) *status.mutable_last_evaluation() = *evaluation_;
  status.clear_actors();
  double steps_per_s = 0;
  for (const auto& [id, actor] : actors_) {
    hanabi_sad::ActorSeen* a = status.add_actors();
    a->set_actor_id(id);
    a->set_seconds_ago(absl::ToDoubleSeconds(now - actor.seen));
    a->set_steps_per_s(actor.steps_per_s);
    if (now - actor.seen <= kActiveActor) steps_per_s += actor.steps_per_s;
  }
  status.set_actor_steps_per_s(steps_per_s);
  return status;
}

grpc::Status LearnerServiceImpl::GetStatus(grpc::ServerContext*,
                                           const hanabi_sad::GetStatusRequest*,
                                           hanabi_sad::GetStatusResponse* response) {
  *response->mutable_status() = Status();
  return grpc::Status::OK;
}

}  // namespace hanabi::learner
