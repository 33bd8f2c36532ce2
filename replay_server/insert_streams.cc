#include "replay_server/insert_streams.h"

#include <algorithm>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/open_files.h"
#include "common/rpc/grpc_support.h"
#include "common/wire/episode_validator.h"
#include "common/wire/insert_stream_owner.h"
#include "spdlog/spdlog.h"

namespace hanabi::replay {
namespace {

using Request = hanabi_sad::InsertEpisodesRequest;
using Response = hanabi_sad::InsertEpisodesResponse;

// How long one wait on the buffer (for the rate limiter to admit an insert) lasts before the
// stream checks for cancellation and shutdown.
constexpr absl::Duration kWaitSlice = absl::Milliseconds(200);
// How often the committer looks for idle streams.
constexpr absl::Duration kIdleCheck = absl::Seconds(1);

const grpc::Status kShuttingDown(grpc::StatusCode::CANCELLED, "the replay server is shutting down");
const grpc::Status kClientCancelled(grpc::StatusCode::CANCELLED, "client cancelled");

// A store that cannot log or sync an insert: the stream ends unacknowledged (UNAVAILABLE) and
// the actor resends after reconnecting. Logged here, where the store's failure is handled.
grpc::Status StoreWriteFailed(const absl::Status& s) {
  spdlog::error("{}; ending an insert stream unacknowledged", std::string(s.message()));
  return grpc::Status(grpc::StatusCode::UNAVAILABLE, std::string(s.message()));
}

// A stream refused before anything is read: it answers with its status and is gone.
class RefusedStream final : public grpc::ServerBidiReactor<Request, Response> {
 public:
  explicit RefusedStream(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

std::string OwnerOf(const grpc::CallbackServerContext& context) {
  const auto& metadata = context.client_metadata();
  auto it = metadata.find(kInsertStreamOwnerMetadata);
  if (it == metadata.end()) return "";
  // Bounded like an actor_id (and its incarnation): it is held for the stream's life.
  return std::string(it->second.data(), std::min<size_t>(it->second.size(), kMaxActorIdBytes + 32));
}

}  // namespace

// One InsertEpisodes stream. Its requests are read one at a time: the next read starts once
// the worker is done with the previous request (its acknowledgement may still wait for the
// fsync). gRPC's reactions, the worker and the committer meet under mu_; no reaction is started
// (StartRead, StartWrite, Finish) with mu_ held, as gRPC may run the next one inline.
class InsertStream final : public grpc::ServerBidiReactor<Request, Response> {
 public:
  InsertStream(InsertStreams* streams, grpc::CallbackServerContext* context)
      : streams_(streams),
        context_(context),
        owner_(OwnerOf(*context)),
        peer_(context->peer()),
        last_activity_(absl::Now()) {}

  const std::string& owner() const { return owner_; }
  const std::string& peer() const { return peer_; }
  bool cancelled() const { return cancelled_; }

  // After it is tracked: the first read.
  void Begin(std::shared_ptr<InsertStream> self) {
    {
      absl::MutexLock lock(&mu_);
      self_ = std::move(self);
    }
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    std::optional<grpc::Status> finish;
    std::shared_ptr<InsertStream> submit;
    {
      absl::MutexLock lock(&mu_);
      if (ok && !end_.has_value()) {
        processing_ = true;
        last_activity_ = absl::Now();
        submit = self_;
      } else {
        reading_done_ = true;
        finish = FinishLocked();
      }
    }
    if (finish) FinishNow(*finish);
    if (submit == nullptr) return;
    // Processed here, on gRPC's thread, when nothing of it can wait (the rate limiter admits
    // it): a hand-off to a worker costs two context switches a request. A request the limiter
    // would hold back goes to the workers, so that no gRPC thread waits on it.
    if (streams_->buffer_->AdmitsInserts(request_.episodes_size())) {
      Process();
    } else {
      streams_->Submit(std::move(submit));
    }
  }

  void OnWriteDone(bool ok) override {
    const Response* next = nullptr;
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      writes_.pop_front();
      writing_ = false;
      if (!ok) {
        writes_.clear();
        if (!end_) end_ = grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
      } else if (!writes_.empty()) {
        writing_ = true;
        next = &writes_.front();
      }
      finish = FinishLocked();
    }
    if (next != nullptr) StartWrite(next);
    if (finish) FinishNow(*finish);
  }

  void OnCancel() override {
    cancelled_ = true;
    End(kClientCancelled);
  }

  void OnDone() override {
    std::shared_ptr<InsertStream> self;
    {
      absl::MutexLock lock(&mu_);
      self = std::move(self_);  // the last reference, but for a worker's or the committer's
      done_ = true;             // gRPC frees the context once this returns
    }
    streams_->Untrack(this);  // if it was never finished by FinishNow (it always is)
    streams_->Done();
  }

  // The worker's part: the request just read, episode by episode; its response then goes to
  // the committer (with a store) or is written.
  void Process() {
    Response response;
    uint64_t ticket = 0;
    grpc::Status failed;
    for (hanabi_sad::Episode& episode : *request_.mutable_episodes()) {
      failed = streams_->InsertOne(*this, std::move(episode), response.add_results(), &ticket);
      if (!failed.ok()) break;
    }
    request_.Clear();
    const bool commit = failed.ok() && streams_->store_ != nullptr && streams_->store_->logging();
    const Response* write = nullptr;
    std::optional<grpc::Status> finish;
    bool read = false;
    std::shared_ptr<InsertStream> self;
    {
      absl::MutexLock lock(&mu_);
      processing_ = false;
      last_activity_ = absl::Now();
      if (!failed.ok()) {
        if (!end_) end_ = failed;
      } else if (commit) {
        ++acks_pending_;
        self = self_;
      } else {
        write = QueueWriteLocked(std::move(response));
      }
      finish = FinishLocked();
      read = !end_.has_value() && !finish.has_value();
    }
    // Acknowledged only once logged and flushed (replay.wal_sync_interval_ms): the committer's
    // fsync serves every stream waiting, and this stream reads its next request meanwhile.
    if (commit) streams_->Commit({std::move(self), ticket, std::move(response)});
    if (write != nullptr) StartWrite(write);
    if (finish) FinishNow(*finish);
    if (read) StartRead(&request_);
  }

  // The committer's part: the fsync's outcome for one of this stream's responses.
  void Committed(const absl::Status& synced, Response response) {
    const Response* write = nullptr;
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      --acks_pending_;
      if (!synced.ok()) {
        if (!end_) end_ = StoreWriteFailed(synced);
      } else if (!end_) {
        write = QueueWriteLocked(std::move(response));
      }
      finish = FinishLocked();
    }
    if (write != nullptr) StartWrite(write);
    if (finish) FinishNow(*finish);
  }

  // Ends the stream with `status` (idle, replaced, shutting down) once nothing of it is in
  // progress; what is not acknowledged yet is not (the actor resends it).
  void End(const grpc::Status& status) {
    std::optional<grpc::Status> finish;
    {
      absl::MutexLock lock(&mu_);
      if (!end_) end_ = status;
      finish = FinishLocked();
    }
    if (finish) FinishNow(*finish);
  }

  // Ends the call at once (idle, replaced, the server's shutdown): `status` is the stream's
  // for the log, and the call is cancelled, as gRPC sends a status only once the read it holds
  // completes, which an idle client's never does. The client sees CANCELLED.
  void Terminate(const grpc::Status& status) {
    End(status);
    absl::MutexLock lock(&mu_);
    if (!done_) context_->TryCancel();
  }

  // Whether the stream read nothing since `since` and has nothing in progress.
  bool IdleSince(absl::Time since) {
    absl::MutexLock lock(&mu_);
    return !finished_ && !end_ && !processing_ && acks_pending_ == 0 && !writing_ &&
           last_activity_ < since;
  }

 private:
  // Finishes the call, untracked first: its quota is free before the client sees the status.
  void FinishNow(const grpc::Status& status) {
    streams_->Untrack(this);
    Finish(status);
  }

  // Queues a response; the one to start writing now, if none is being written.
  const Response* QueueWriteLocked(Response response) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    writes_.push_back(std::move(response));
    if (writing_) return nullptr;
    writing_ = true;
    return &writes_.front();
  }

  // The status to finish with now, once: never while a request is processed, an fsync awaited
  // or a write outstanding (they still use the stream); at once when asked to end or refused,
  // also with a read outstanding (it completes not ok); once the client closed its side and
  // every acknowledgement is written.
  std::optional<grpc::Status> FinishLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (finished_ || processing_ || acks_pending_ > 0 || writing_) return std::nullopt;
    if (end_) {
      finished_ = true;
      return *end_;
    }
    if (reading_done_) {
      finished_ = true;
      return cancelled_ ? kClientCancelled : grpc::Status::OK;
    }
    return std::nullopt;
  }

  InsertStreams* const streams_;
  grpc::CallbackServerContext* const context_;  // valid until OnDone
  const std::string owner_;
  const std::string peer_;
  std::atomic<bool> cancelled_{false};
  Request request_;  // read into by gRPC, then processed by one worker; never both at once

  absl::Mutex mu_;
  std::shared_ptr<InsertStream> self_ ABSL_GUARDED_BY(mu_);  // kept alive until OnDone
  absl::Time last_activity_ ABSL_GUARDED_BY(mu_);
  bool processing_ ABSL_GUARDED_BY(mu_) = false;
  bool reading_done_ ABSL_GUARDED_BY(mu_) = false;
  int acks_pending_ ABSL_GUARDED_BY(mu_) = 0;
  std::deque<Response> writes_ ABSL_GUARDED_BY(mu_);  // front: being written
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  std::optional<grpc::Status> end_ ABSL_GUARDED_BY(mu_);
  bool finished_ ABSL_GUARDED_BY(mu_) = false;
  bool done_ ABSL_GUARDED_BY(mu_) = false;  // OnDone ran

  friend class InsertStreams;
};

int64_t InsertStreams::InsertStreamQuota(const hanabi_sad::ReplayConfig& replay) {
  if (replay.max_insert_streams() > 0) return replay.max_insert_streams();
  // A stream holds no thread, but its connection holds a descriptor: half the limit leaves the
  // rest to the files, the sample streams and the health checks.
  return std::clamp<int64_t>(OpenFileLimit() / 2, 64, 16384);
}

InsertStreams::InsertStreams(const hanabi_sad::RunConfig& config, const GameShape& shape,
                             ReplayBuffer* buffer, ReplayStore* store,
                             std::function<grpc::Status(const grpc::ServerContextBase&)> check_caller)
    : config_(config),
      shape_(shape),
      buffer_(buffer),
      store_(store),
      check_caller_(std::move(check_caller)),
      quota_(InsertStreamQuota(config.replay())),
      idle_(absl::Seconds(config.replay().insert_stream_idle_s())) {
  const int workers = std::max(2u, std::thread::hardware_concurrency());
  for (int i = 0; i < workers; ++i) workers_.emplace_back([this] { Work(); });
  committer_ = std::thread([this] { CommitLoop(); });
}

InsertStreams::~InsertStreams() {
  {
    absl::MutexLock lock(&work_mu_);
    stopping_ = true;
  }
  for (std::thread& w : workers_) w.join();
  committer_.join();
}

grpc::ServerBidiReactor<Request, Response>* InsertStreams::Start(
    grpc::CallbackServerContext* context) {
  if (grpc::Status s = check_caller_(*context); !s.ok()) return new RefusedStream(s);
  auto stream = std::make_shared<InsertStream>(this, context);
  if (grpc::Status s = Track(stream); !s.ok()) return new RefusedStream(s);
  stream->Begin(stream);
  return stream.get();
}

grpc::Status InsertStreams::Track(const std::shared_ptr<InsertStream>& stream) {
  std::shared_ptr<InsertStream> replaced;
  {
    absl::MutexLock lock(&mu_);
    if (shutting_down_) return kShuttingDown;
    if (static_cast<int64_t>(streams_.size()) >= quota_) {
      return grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("the replay server has its ", quota_,
                       " insert streams open (replay.max_insert_streams); try again later"));
    }
    const int per_connection = config_.replay().max_insert_streams_per_connection();
    if (per_peer_[stream->peer()] >= per_connection) {
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          absl::StrCat("this connection has its ", per_connection,
                                       " insert streams open "
                                       "(replay.max_insert_streams_per_connection)"));
    }
    if (!stream->owner().empty()) {
      if (auto it = owners_.find(stream->owner()); it != owners_.end()) {
        replaced = streams_[it->second];
        ++replaced_;
      }
      owners_[stream->owner()] = stream.get();
    }
    streams_[stream.get()] = stream;
    ++per_peer_[stream->peer()];
    ++alive_;
  }
  // Outside the lock: ending a stream may run its OnDone, which untracks it.
  if (replaced != nullptr) {
    replaced->Terminate(grpc::Status(grpc::StatusCode::ABORTED,
                                     "replaced by a newer insert stream of the same actor process"));
  }
  return grpc::Status::OK;
}

void InsertStreams::Untrack(InsertStream* stream) {
  absl::MutexLock lock(&mu_);
  auto it = streams_.find(stream);
  if (it == streams_.end()) return;
  if (--per_peer_[stream->peer()] <= 0) per_peer_.erase(stream->peer());
  if (auto owner = owners_.find(stream->owner());
      owner != owners_.end() && owner->second == stream) {
    owners_.erase(owner);
  }
  streams_.erase(it);
}

void InsertStreams::BeginShutdown() {
  std::vector<std::shared_ptr<InsertStream>> open;
  {
    absl::MutexLock lock(&mu_);
    shutting_down_ = true;
    for (const auto& [raw, stream] : streams_) open.push_back(stream);
  }
  for (const auto& stream : open) stream->Terminate(kShuttingDown);
}

void InsertStreams::AwaitEnded(absl::Time deadline) {
  absl::MutexLock lock(&mu_);
  auto ended = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return alive_ == 0; };
  mu_.AwaitWithDeadline(absl::Condition(&ended), deadline);
}

void InsertStreams::Done() {
  absl::MutexLock lock(&mu_);
  --alive_;
}

InsertStreams::Stats InsertStreams::stats() const {
  absl::MutexLock lock(&mu_);
  return {static_cast<int64_t>(streams_.size()), idled_, replaced_};
}

void InsertStreams::Submit(std::shared_ptr<InsertStream> stream) {
  absl::MutexLock lock(&work_mu_);
  work_.push_back(std::move(stream));
}

void InsertStreams::Work() {
  while (true) {
    std::shared_ptr<InsertStream> stream;
    {
      absl::MutexLock lock(&work_mu_);
      auto ready = [this]() ABSL_SHARED_LOCKS_REQUIRED(work_mu_) {
        return stopping_ || !work_.empty();
      };
      work_mu_.Await(absl::Condition(&ready));
      if (work_.empty()) return;  // stopping, nothing left
      stream = std::move(work_.front());
      work_.pop_front();
    }
    stream->Process();
  }
}

void InsertStreams::Commit(struct Commit commit) {
  absl::MutexLock lock(&work_mu_);
  commits_.push_back(std::move(commit));
}

void InsertStreams::CommitLoop() {
  absl::Time next_idle_check = absl::Now() + kIdleCheck;
  while (true) {
    std::deque<struct Commit> batch;
    {
      absl::MutexLock lock(&work_mu_);
      auto ready = [this]() ABSL_SHARED_LOCKS_REQUIRED(work_mu_) {
        return stopping_ || !commits_.empty();
      };
      work_mu_.AwaitWithDeadline(absl::Condition(&ready), next_idle_check);
      if (stopping_ && commits_.empty()) return;
      batch.swap(commits_);
    }
    if (!batch.empty()) {
      // One fsync for every response logged since the last: each waits for its stream's
      // records, and the largest ticket covers them all.
      uint64_t ticket = 0;
      for (const struct Commit& c : batch) ticket = std::max(ticket, c.ticket);
      const absl::Status synced = ticket > 0 ? store_->Sync(ticket) : absl::OkStatus();
      for (struct Commit& c : batch) c.stream->Committed(synced, std::move(c.response));
    }
    if (const absl::Time now = absl::Now(); now >= next_idle_check) {
      EndIdleStreams(now);
      next_idle_check = now + kIdleCheck;
    }
  }
}

void InsertStreams::EndIdleStreams(absl::Time now) {
  std::vector<std::shared_ptr<InsertStream>> idle;
  {
    absl::MutexLock lock(&mu_);
    for (const auto& [raw, stream] : streams_) {
      if (stream->IdleSince(now - idle_)) idle.push_back(stream);
    }
    idled_ += static_cast<int64_t>(idle.size());
  }
  for (const auto& stream : idle) {
    stream->Terminate(grpc::Status(
        grpc::StatusCode::UNAVAILABLE,
        absl::StrCat("the insert stream sent nothing for ", absl::FormatDuration(idle_),
                     " (replay.insert_stream_idle_s); open a new one to send more")));
  }
}

grpc::Status InsertStreams::InsertOne(const InsertStream& stream, hanabi_sad::Episode episode,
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
           !stream.cancelled());
  if (!outcome.ok()) {
    if (stream.cancelled()) return kClientCancelled;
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

}  // namespace hanabi::replay
