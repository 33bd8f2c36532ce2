#include "learner/learner_service.h"

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/base/tokens.h"
#include "common/model/model_weights.h"
#include "common/wire/episode_validator.h"

namespace hanabi::learner {
namespace {

// An actor counts towards the run's steps/s while its last weights request is this recent
// (actors ask every actor.weights_poll_s, 1 s by default).
constexpr absl::Duration kActiveActor = absl::Seconds(30);

grpc::Status CheckActorId(const std::string& actor_id, bool required) {
  if (required && actor_id.empty()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "actor_id must be set");
  }
  if (actor_id.size() > kMaxActorIdBytes) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("actor_id has ", actor_id.size(), " bytes; at most ",
                                     kMaxActorIdBytes, " are accepted"));
  }
  return grpc::Status::OK;
}

}  // namespace

const MethodRoles& LearnerServiceImpl::Roles() {
  static const MethodRoles* const roles =
      new MethodRoles(RolesOfMethods(hanabi_sad::LearnerService::service_full_name(),
                                     {{"GetWeights", {Role::kActor, Role::kLearner}},
                                      {"RegisterActor", {Role::kActor}},
                                      {"GetConfig", kAnyRole},
                                      {"GetStatus", kAnyRole}}));
  return *roles;
}

grpc::Status LearnerServiceImpl::CheckCaller(const grpc::ServerContextBase& context,
                                             absl::string_view method) const {
  return security_->CheckCaller(context, Roles(), hanabi_sad::LearnerService::service_full_name(),
                                method);
}

LearnerServiceImpl::LearnerServiceImpl(const hanabi_sad::RunConfig& config, int64_t max_chunk_bytes,
                                       const Security* security)
    : config_(config),
      max_chunk_bytes_(max_chunk_bytes),
      security_(security),
      incarnation_(RandomIncarnation()) {}

absl::Status LearnerServiceImpl::Publish(R2d2Net& net, int64_t updates) {
  auto published = std::make_shared<Published>();
  published->version = updates;
  published->tensors = ExportWeights(net);
  if (absl::Status s = CheckWeightsFinite(published->tensors); !s.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the weights at update ", updates, " are not published: ", s.message()));
  }
  absl::MutexLock lock(&mu_);
  version_ = updates;
  published_ = std::move(published);
  return absl::OkStatus();
}

int64_t LearnerServiceImpl::version() const {
  absl::MutexLock lock(&mu_);
  return version_;
}

absl::StatusOr<std::shared_ptr<const SerializedChunks>> LearnerServiceImpl::Serialized(
    Published& published, hanabi_sad::DType encoding) {
  if (encoding == hanabi_sad::DTYPE_UNSPECIFIED) encoding = hanabi_sad::DTYPE_FLOAT32;
  // Held while serializing, so concurrent first pulls of one encoding serialize it once.
  absl::MutexLock lock(&published.mu);
  auto& cached = published.serialized[encoding];
  if (cached != nullptr) return cached;
  ASSIGN_OR_RETURN(std::vector<hanabi_sad::NamedTensor> encoded,
                   EncodeWeights(published.tensors, encoding));
  std::vector<hanabi_sad::WeightsChunk> chunks =
      ChunkWeights(published.version, published.version, std::move(encoded), max_chunk_bytes_);
  chunks[0].set_incarnation(incarnation_);
  auto serialized = std::make_shared<SerializedChunks>(chunks.size());
  for (size_t i = 0; i < chunks.size(); ++i) {
    bool own_buffer = false;
    if (grpc::Status s = grpc::SerializationTraits<hanabi_sad::WeightsChunk>::Serialize(
            chunks[i], &(*serialized)[i], &own_buffer);
        !s.ok()) {
      return absl::InternalError(absl::StrCat("serializing weights: ", s.error_message()));
    }
  }
  cached = std::move(serialized);
  return cached;
}

WeightsAnswer LearnerServiceImpl::AnswerWeights(const grpc::ServerContextBase& context,
                                                const hanabi_sad::GetWeightsRequest& request) {
  if (auto s = CheckCaller(context, "GetWeights"); !s.ok()) return {s, nullptr};
  if (auto s = CheckActorId(request.actor_id(), false); !s.ok()) return {s, nullptr};
  const bool same_learner = request.have_incarnation() == incarnation_;
  if (!request.actor_id().empty()) {
    absl::MutexLock lock(&actors_mu_);
    ActorRecord& record = Seen(request.actor_id(), absl::Now());
    record.steps_per_s = request.steps_per_s();
    record.weights_version = same_learner ? request.have_version() : -1;
  }
  std::shared_ptr<Published> published;
  int64_t newest;
  {
    absl::MutexLock lock(&mu_);
    newest = version_;
    if (published_ == nullptr || (same_learner && request.have_version() >= version_)) {
      return {grpc::Status::OK, nullptr, newest};  // nothing newer: no body
    }
    published = published_;  // shared: serializing and writing happen outside the lock
  }
  auto chunks = Serialized(*published, request.encoding());
  if (!chunks.ok()) {
    return {
        grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, std::string(chunks.status().message())),
        nullptr, newest};
  }
  int64_t bytes = 0;
  for (const grpc::ByteBuffer& chunk : **chunks) bytes += static_cast<int64_t>(chunk.Length());
  absl::MutexLock lock(&mu_);
  ++weights_pulls_;
  weights_bytes_served_ += bytes;
  return {grpc::Status::OK, *std::move(chunks), newest};
}

namespace {

// Writes the chunks one after another (the next once gRPC is done with the previous), then
// finishes with the answer's status; a client gone ends it CANCELLED.
class WeightsWriter final : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  explicit WeightsWriter(WeightsAnswer answer) : answer_(std::move(answer)) { Next(); }
  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "client gone"));
      return;
    }
    Next();
  }
  void OnDone() override { delete this; }

 private:
  void Next() {
    if (!answer_.status.ok() || answer_.chunks == nullptr || next_ == answer_.chunks->size()) {
      Finish(answer_.status);
      return;
    }
    StartWrite(&(*answer_.chunks)[next_++]);
  }
  const WeightsAnswer answer_;
  size_t next_ = 0;
};

}  // namespace

grpc::ServerWriteReactor<grpc::ByteBuffer>* WriteWeightsAnswer(WeightsAnswer answer) {
  return new WeightsWriter(std::move(answer));
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* LearnerServiceImpl::GetWeights(
    grpc::CallbackServerContext* context, const grpc::ByteBuffer* request) {
  hanabi_sad::GetWeightsRequest parsed;
  grpc::ByteBuffer copy(*request);
  if (grpc::Status s =
          grpc::SerializationTraits<hanabi_sad::GetWeightsRequest>::Deserialize(&copy, &parsed);
      !s.ok()) {
    return WriteWeightsAnswer(
        {grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                      absl::StrCat("GetWeightsRequest does not parse: ", s.error_message())),
         nullptr});
  }
  WeightsAnswer answer = AnswerWeights(*context, parsed);
  if (answer.status.ok()) {
    context->AddTrailingMetadata(kNewestWeightsVersionMetadata,
                                 absl::StrCat(answer.newest_version));
  }
  return WriteWeightsAnswer(std::move(answer));
}

LearnerServiceImpl::ActorRecord& LearnerServiceImpl::Seen(const std::string& actor_id,
                                                          absl::Time now) {
  auto it = actors_.find(actor_id);
  if (it == actors_.end() && actors_.size() >= kMaxActors) {
    // Full: forget the stale records, or else the oldest one.
    for (auto a = actors_.begin(); a != actors_.end();) {
      a = now - a->second.seen > kForgetActor ? actors_.erase(a) : std::next(a);
    }
    if (actors_.size() >= kMaxActors) {
      auto oldest = actors_.begin();
      for (auto a = actors_.begin(); a != actors_.end(); ++a) {
        if (a->second.seen < oldest->second.seen) oldest = a;
      }
      actors_.erase(oldest);
    }
  }
  ActorRecord& record = actors_[actor_id];
  record.seen = now;
  return record;
}

void LearnerServiceImpl::ExpireLeases(absl::Time now) {
  for (auto it = leases_.begin(); it != leases_.end();) {
    it = it->second.expires < now ? leases_.erase(it) : std::next(it);
  }
}

void LearnerServiceImpl::HoldSlotsForRenewals() {
  absl::MutexLock lock(&mu_);
  renewals_only_until_ = absl::Now() + absl::Seconds(config_.actor().lease_s() / 2);
}

grpc::Status LearnerServiceImpl::RegisterActor(grpc::ServerContext* context,
                                               const hanabi_sad::RegisterActorRequest* request,
                                               hanabi_sad::RegisterActorResponse* response) {
  if (auto s = CheckCaller(*context, "RegisterActor"); !s.ok()) return s;
  if (auto s = CheckActorId(request->actor_id(), true); !s.ok()) return s;
  if (!request->lease_token().empty() && !request->has_want_index()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "a lease_token renews a slot: want_index must name it");
  }
  if (request->has_want_index() && request->lease_token().empty()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "a renewal (want_index) needs the lease_token its lease was granted with");
  }
  const absl::Time now = absl::Now();
  absl::MutexLock lock(&mu_);
  ExpireLeases(now);
  int index = -1;
  std::string token;
  if (request->has_want_index()) {  // a renewal: the token holds the lease, not the actor_id
    if (auto s = CheckRenewalLocked(request->want_index(), request->lease_token()); !s.ok()) {
      return s;
    }
    index = request->want_index();
    token = request->lease_token();
  } else {
    if (auto s = FreeSlotLocked(now, &index); !s.ok()) return s;
    token = RandomToken();
  }
  leases_[index] = {request->actor_id(), token, now + absl::Seconds(config_.actor().lease_s())};
  response->set_actor_index(index);
  response->set_num_actors(config_.actor().num_actors());
  response->set_lease_s(config_.actor().lease_s());
  response->set_lease_token(token);
  return grpc::Status::OK;
}

grpc::Status LearnerServiceImpl::CheckRenewalLocked(int want, const std::string& token) const {
  const int slots = config_.actor().num_actors();
  if (want < 0 || want >= slots) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                        absl::StrCat("slot ", want, " is not one of the run's ", slots,
                                     " actor slots (actor.num_actors)"));
  }
  if (auto held = leases_.find(want);
      held != leases_.end() && !SameSecret(token, held->second.token)) {
    return grpc::Status(
        grpc::StatusCode::FAILED_PRECONDITION,
        absl::StrCat("slot ", want, " is leased to another actor (", held->second.actor_id,
                     "); this actor's lease expired or was never its own"));
  }
  // Held under this token, or free (expired, or a restarted learner that never saw it).
  return grpc::Status::OK;
}

grpc::Status LearnerServiceImpl::FreeSlotLocked(absl::Time now, int* index) const {
  if (now < renewals_only_until_) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat(
            "the learner resumed a run; its slots wait for their actors' renewals for ",
            absl::FormatDuration(absl::Trunc(renewals_only_until_ - now, absl::Seconds(1))),
            " more"));
  }
  const int slots = config_.actor().num_actors();
  for (int slot = 0; slot < slots; ++slot) {
    if (leases_.count(slot) == 0) {
      *index = slot;
      return grpc::Status::OK;
    }
  }
  return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      absl::StrCat("all ", slots,
                                   " actor slots are leased (raise actor.num_actors to run "
                                   "more actors)"));
}

grpc::Status LearnerServiceImpl::GetConfig(grpc::ServerContext* context,
                                           const hanabi_sad::GetConfigRequest*,
                                           hanabi_sad::GetConfigResponse* response) {
  if (auto s = CheckCaller(*context, "GetConfig"); !s.ok()) return s;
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

hanabi_sad::LearnerStatus LearnerServiceImpl::Status(bool include_actors) const {
  const absl::Time now = absl::Now();
  hanabi_sad::LearnerStatus status;
  std::map<std::string, int> slots;
  {
    absl::MutexLock lock(&mu_);
    status = status_;
    status.set_weights_version(version_);
    status.set_incarnation(absl::StrCat(absl::Hex(incarnation_)));
    status.set_uptime_s(absl::ToDoubleSeconds(now - start_));
    status.set_weights_pulls(weights_pulls_);
    status.set_weights_bytes_served(weights_bytes_served_);
    if (evaluation_) *status.mutable_last_evaluation() = *evaluation_;
    if (include_actors) {
      for (const auto& [slot, lease] : leases_) {
        if (lease.expires >= now) slots[lease.actor_id] = slot;
      }
    }
  }
  status.clear_actors();
  absl::MutexLock lock(&actors_mu_);
  double steps_per_s = 0;
  for (const auto& [id, actor] : actors_) {
    if (now - actor.seen > kForgetActor) continue;
    if (now - actor.seen <= kActiveActor) steps_per_s += actor.steps_per_s;
    if (!include_actors) continue;
    hanabi_sad::ActorSeen* a = status.add_actors();
    a->set_actor_id(id);
    a->set_seconds_ago(absl::ToDoubleSeconds(now - actor.seen));
    a->set_steps_per_s(actor.steps_per_s);
    a->set_weights_version(actor.weights_version);
    const auto slot = slots.find(id);
    a->set_actor_index(slot == slots.end() ? -1 : slot->second);
  }
  status.set_actor_steps_per_s(steps_per_s);
  return status;
}

grpc::Status LearnerServiceImpl::GetStatus(grpc::ServerContext* context,
                                           const hanabi_sad::GetStatusRequest* request,
                                           hanabi_sad::GetStatusResponse* response) {
  if (auto s = CheckCaller(*context, "GetStatus"); !s.ok()) return s;
  *response->mutable_status() = Status(request->include_actors());
  return grpc::Status::OK;
}

}  // namespace hanabi::learner
