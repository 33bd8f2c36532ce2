#include "actor/episode_sender.h"

#include <unistd.h>

#include <algorithm>
#include <cassert>
#include <cerrno>
#include <cstring>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/insert_stream_owner.h"
#include "common/wire/episode_digest.h"
#include "spdlog/spdlog.h"

namespace hanabi::actor {

EpisodeSender::EpisodeSender(const EpisodeSenderOptions& options) : options_(options) {
  assert(options_.channel != nullptr);
  thread_ = std::thread([this] { Loop(); });
}

EpisodeSender::~EpisodeSender() {
  if (thread_.joinable()) Stop(absl::ZeroDuration());
}

bool EpisodeSender::Send(hanabi_sad::Episode episode) {
  absl::MutexLock lock(&mu_);
  auto room = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    return stopping_ || abandon_ || static_cast<int>(queue_.size()) < options_.queue_episodes;
  };
  if (!room()) {
    ++stats_.waiting_senders;
    mu_.Await(absl::Condition(&room));
    --stats_.waiting_senders;
  }
  if (stopping_ || abandon_) return false;
  queue_.push_back(std::move(episode));
  stats_.queued = static_cast<int64_t>(queue_.size());
  return true;
}

int64_t EpisodeSender::Stop(absl::Duration deadline) {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
    // Paused (the actor's lease ended), nothing more may go: the queue is left unsent.
    auto drained = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
      return queue_.empty() || paused_;
    };
    mu_.AwaitWithTimeout(absl::Condition(&drained), deadline);
    abandon_ = true;
    if (context_ != nullptr) context_->TryCancel();
  }
  thread_.join();
  absl::MutexLock lock(&mu_);
  return static_cast<int64_t>(queue_.size());
}

void EpisodeSender::SetPaused(bool paused) {
  absl::MutexLock lock(&mu_);
  paused_ = paused;
}

absl::Status EpisodeSender::failure() const {
  absl::MutexLock lock(&mu_);
  return failure_;
}

EpisodeSender::Stats EpisodeSender::stats() const {
  absl::MutexLock lock(&mu_);
  return stats_;
}

std::vector<double> EpisodeSender::AckLatenciesMs() const {
  absl::MutexLock lock(&mu_);
  return std::vector<double>(ack_latencies_ms_.begin(), ack_latencies_ms_.end());
}

void EpisodeSender::Loop() {
  auto stub = hanabi_sad::ReplayService::NewStub(options_.channel);
  absl::Duration backoff = options_.min_backoff;
  bool first = true;
  while (true) {
    const StreamEnd end = RunStream(*stub);
    if (end == StreamEnd::kDone) return;
    if (end == StreamEnd::kNothingPending) {
      // A stream that was up ended with nothing unacknowledged (the server idled it out, or
      // went away while there was nothing to send): the next one opens once there is
      // something to send, at once, with the back-off reset.
      absl::MutexLock lock(&mu_);
      auto work = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
        return abandon_ || stopping_ || !queue_.empty();
      };
      mu_.Await(absl::Condition(&work));
      if (abandon_ || (stopping_ && queue_.empty())) return;
      backoff = options_.min_backoff;
      first = true;
      continue;
    }
    {
      absl::MutexLock lock(&mu_);
      if (abandon_) return;
      stats_.connected = false;
      ++stats_.reconnects;
      if (first || backoff >= options_.max_backoff) {
        spdlog::warn(
            "replay server at {} unreachable; {} episodes queued; retrying every {} at "
            "most",
            options_.replay_address, queue_.size(), absl::FormatDuration(backoff));
      }
      first = false;
      // Sleep, but wake for a stop.
      auto abandoned = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return abandon_; };
      mu_.AwaitWithTimeout(absl::Condition(&abandoned), backoff);
      if (abandon_) return;
    }
    backoff = std::min(backoff * 2, options_.max_backoff);
  }
}

EpisodeSender::StreamEnd EpisodeSender::RunStream(hanabi_sad::ReplayService::Stub& stub) {
  grpc::ClientContext context;
  {
    absl::MutexLock lock(&mu_);
    if (abandon_) return StreamEnd::kDone;
    context_ = &context;
    sent_ = 0;
    in_flight_.clear();
    broken_ = false;
    answered_ = false;
  }
  if (!options_.owner.empty()) context.AddMetadata(kInsertStreamOwnerMetadata, options_.owner);
  std::unique_ptr<Stream> stream = stub.InsertEpisodes(&context);
  std::thread reader([&] { ReadAcknowledgements(*stream, context); });
  WriteRequests(*stream);
  reader.join();
  const grpc::Status status = stream->Finish();
  absl::MutexLock lock(&mu_);
  context_ = nullptr;
  // Everything written but unacknowledged goes again, from the first unacknowledged on.
  const bool unacknowledged = sent_ > 0;
  stats_.resent += static_cast<int64_t>(sent_);
  sent_ = 0;
  in_flight_.clear();
  const bool done = !broken_ && queue_.empty();
  if (IsPermanentRefusal(status) && !abandon_) {
    // The token is refused (revoked, rotated, another role's): stop for good, say why.
    failure_ = absl::FailedPreconditionError(absl::StrCat(
        "the replay server at ", options_.replay_address,
        " refuses this actor's episodes (retrying cannot mend it): ", status.error_message()));
    spdlog::error("{}; {} episodes unsent", std::string(failure_.message()), queue_.size());
    abandon_ = true;
    return StreamEnd::kDone;
  }
  if (done || abandon_) return StreamEnd::kDone;
  if (answered_ && !unacknowledged) {
    spdlog::info("insert stream to {} ended with nothing unacknowledged ({}); opening another "
                 "when there is an episode to send",
                 options_.replay_address, status.ok() ? "closed" : status.error_message());
    return StreamEnd::kNothingPending;
  }
  spdlog::warn("insert stream to {} broke: {}", options_.replay_address,
               status.ok() ? "it ended with episodes unacknowledged" : status.error_message());
  return StreamEnd::kBroken;
}

void EpisodeSender::WriteRequests(Stream& stream) {
  std::vector<const hanabi_sad::Episode*> batch;
  while (true) {
    hanabi_sad::InsertEpisodesRequest request;
    batch.clear();
    {
      absl::MutexLock lock(&mu_);
      auto work = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
        const bool unsent = sent_ < queue_.size();
        return abandon_ || broken_ ||
               (unsent && !paused_ && static_cast<int>(in_flight_.size()) < options_.window) ||
               (stopping_ && !unsent);
      };
      mu_.Await(absl::Condition(&work));
      if (abandon_ || broken_) return;
      if (stopping_ && sent_ == queue_.size()) break;  // all written: close our side
      // The oldest unsent episodes, up to the batch and byte limits.
      int64_t bytes = 0;
      const size_t end = std::min(queue_.size(), sent_ + options_.max_batch_episodes);
      for (size_t i = sent_; i < end; ++i) {
        bytes += queue_[i].ByteSizeLong();
        if (i > sent_ && bytes > options_.max_message_bytes / 2) break;
        batch.push_back(&queue_[i]);
      }
      sent_ += batch.size();
      in_flight_.push_back({static_cast<int>(batch.size()), absl::Now()});
      ++stats_.requests;
    }
    // Lent to the request, not copied (an episode is about 14 KB), outside the lock (Send and
    // the reader go on meanwhile): a deque's elements stay where they are when others are
    // pushed at the back or popped at the front, and these are popped only once acknowledged,
    // after this request is written. Write serializes the request before it returns, and the
    // episodes are taken back then.
    for (const hanabi_sad::Episode* e : batch) {
      request.mutable_episodes()->AddAllocated(const_cast<hanabi_sad::Episode*>(e));
    }
    const bool written = stream.Write(request);
    while (request.episodes_size() > 0) (void)request.mutable_episodes()->ReleaseLast();
    if (!written) {
      // The call is over (the server ended it, or the connection broke): the reader's Read
      // ends by itself. No TryCancel, which would hide the server's status.
      absl::MutexLock lock(&mu_);
      broken_ = true;
      return;
    }
  }
  stream.WritesDone();
}

std::string EpisodeSender::Mismatch(const hanabi_sad::InsertEpisodesResponse& response) const {
  // One response per request, in order, one result per episode of it, in order.
  if (in_flight_.empty() || response.results_size() != in_flight_.front().episodes) {
    return absl::StrCat(response.results_size(), " results for a request of ",
                        in_flight_.empty() ? 0 : in_flight_.front().episodes, " episodes");
  }
  for (int i = 0; i < response.results_size(); ++i) {
    const hanabi_sad::InsertResult& result = response.results(i);
    const hanabi_sad::Episode& oldest = queue_[i];
    if (result.actor_id() != oldest.actor_id() || result.incarnation() != oldest.incarnation() ||
        result.sequence() != oldest.sequence()) {
      return absl::StrCat("result for ", result.actor_id(), "/", absl::Hex(result.incarnation()),
                          "/", result.sequence(), " where ", oldest.actor_id(), "/",
                          absl::Hex(oldest.incarnation()), "/", oldest.sequence(), " was expected");
    }
  }
  return "";
}

void EpisodeSender::Acknowledge(const hanabi_sad::InsertEpisodesResponse& response) {
  std::string acknowledged;
  for (const auto& result : response.results()) {
    if (result.error_code() != 0) {
      ++stats_.rejected;
      spdlog::error("replay server rejected episode {}/{:x}/{}: {}", result.actor_id(),
                    result.incarnation(), result.sequence(), result.error());
    } else {
      ++stats_.acknowledged;
      if (options_.acknowledged_log_fd >= 0) {
        absl::StrAppend(&acknowledged, result.actor_id(), " ", absl::Hex(result.incarnation()), " ",
                        result.sequence(), " ", EpisodeDigestHex(queue_.front()), "\n");
      }
    }
    queue_.pop_front();
    --sent_;
  }
  if (!acknowledged.empty() &&
      ::write(options_.acknowledged_log_fd, acknowledged.data(), acknowledged.size()) !=
          static_cast<ssize_t>(acknowledged.size())) {
    spdlog::warn("cannot append to the acknowledged-episodes log: {}", strerror(errno));
  }
  ack_latencies_ms_.push_back(absl::ToDoubleMilliseconds(absl::Now() - in_flight_.front().written));
  if (ack_latencies_ms_.size() > kKeptLatencies) ack_latencies_ms_.pop_front();
  in_flight_.pop_front();
  stats_.queued = static_cast<int64_t>(queue_.size());
}

void EpisodeSender::ReadAcknowledgements(Stream& stream, grpc::ClientContext& context) {
  bool announced = false;
  hanabi_sad::InsertEpisodesResponse response;
  while (stream.Read(&response)) {
    if (!announced) {
      spdlog::info("sending episodes to the replay server at {} ({} requests in flight at most)",
                   options_.replay_address, options_.window);
      announced = true;
    }
    absl::MutexLock lock(&mu_);
    stats_.connected = true;
    answered_ = true;
    if (const std::string mismatch = Mismatch(response); !mismatch.empty()) {
      spdlog::error("replay server at {} answered out of order ({}); reconnecting",
                    options_.replay_address, mismatch);
      broken_ = true;
      context.TryCancel();
      return;
    }
    Acknowledge(response);
  }
  // The stream ended before everything written was acknowledged. No TryCancel: the call is
  // over, so a write fails by itself, and cancelling would hide the server's status (a refused
  // token must reach RunStream as what it is, not as CANCELLED). The writer wakes on broken_.
  absl::MutexLock lock(&mu_);
  if (sent_ > 0 || (!stopping_ && !abandon_)) broken_ = true;
}

}  // namespace hanabi::actor
