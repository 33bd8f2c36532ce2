#include "actor/episode_sender.h"

#include <algorithm>
#include <utility>

#include "spdlog/spdlog.h"

namespace hanabi::actor {

EpisodeSender::EpisodeSender(const EpisodeSenderOptions& options) : options_(options) {
  thread_ = std::thread([this] { Loop(); });
}

EpisodeSender::~EpisodeSender() {
  if (thread_.joinable()) Stop(absl::ZeroDuration());
}

bool EpisodeSender::Send(hanabi_sad::Episode episode) {
  absl::MutexLock lock(&mu_);
  auto room = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
    return stopping_ || static_cast<int>(queue_.size()) < options_.queue_episodes;
  };
  mu_.Await(absl::Condition(&room));
  if (stopping_) return false;
  queue_.push_back(std::move(episode));
  stats_.queued = static_cast<int64_t>(queue_.size());
  return true;
}

int64_t EpisodeSender::Stop(absl::Duration deadline) {
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
    auto drained = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) { return queue_.empty(); };
    mu_.AwaitWithTimeout(absl::Condition(&drained), deadline);
    abandon_ = true;
    if (context_ != nullptr) context_->TryCancel();
  }
  thread_.join();
  absl::MutexLock lock(&mu_);
  return static_cast<int64_t>(queue_.size());
}

EpisodeSender::Stats EpisodeSender::stats() const {
  absl::MutexLock lock(&mu_);
  return stats_;
}

void EpisodeSender::Loop() {
  grpc::ChannelArguments args;
  args.SetMaxSendMessageSize(static_cast<int>(options_.max_message_bytes));
  args.SetMaxReceiveMessageSize(static_cast<int>(options_.max_message_bytes));
  auto stub = hanabi_sad::ReplayService::NewStub(grpc::CreateCustomChannel(
      options_.replay_address,
      options_.credentials != nullptr ? options_.credentials : grpc::InsecureChannelCredentials(),
      args));
  absl::Duration backoff = options_.min_backoff;
  bool first = true;
  while (true) {
    if (RunStream(*stub)) return;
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

bool EpisodeSender::RunStream(hanabi_sad::ReplayService::Stub& stub) {
  grpc::ClientContext context;
  {
    absl::MutexLock lock(&mu_);
    if (abandon_) return true;
    context_ = &context;
  }
  auto stream = stub.InsertEpisodes(&context);
  bool done = false;
  bool announced = false;
  while (true) {
    hanabi_sad::InsertEpisodesRequest request;
    {
      absl::MutexLock lock(&mu_);
      auto work = [this]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
        return abandon_ || !queue_.empty() || stopping_;
      };
      mu_.Await(absl::Condition(&work));
      if (abandon_ || (stopping_ && queue_.empty())) {
        done = true;
        break;
      }
      // The oldest unacknowledged episodes, resent as they are after a broken stream.
      int64_t bytes = 0;
      const int n = std::min<int>(options_.max_batch_episodes, static_cast<int>(queue_.size()));
      for (int i = 0; i < n; ++i) {
        bytes += queue_[i].ByteSizeLong();
        if (i > 0 && bytes > options_.max_message_bytes / 2) break;
        *request.add_episodes() = queue_[i];
      }
      in_flight_ = request.episodes_size();
    }
    hanabi_sad::InsertEpisodesResponse response;
    if (!stream->Write(request) || !stream->Read(&response)) break;
    if (!announced) {
      spdlog::info("sending episodes to the replay server at {}", options_.replay_address);
      announced = true;
    }
    absl::MutexLock lock(&mu_);
    stats_.connected = true;
    for (const auto& result : response.results()) {
      if (result.error_code() != 0) {
        ++stats_.rejected;
        spdlog::error("replay server rejected episode {}/{}: {}", result.actor_id(),
                      result.sequence(), result.error());
      } else {
        ++stats_.acknowledged;
      }
    }
    for (int i = 0; i < response.results_size() && !queue_.empty(); ++i) queue_.pop_front();
    in_flight_ = 0;
    stats_.queued = static_cast<int64_t>(queue_.size());
  }
  if (done) stream->WritesDone();
  const grpc::Status status = stream->Finish();
  absl::MutexLock lock(&mu_);
  context_ = nullptr;
  if (in_flight_ > 0) stats_.resent += in_flight_;
  in_flight_ = 0;
  if (!done && !abandon_) {
    spdlog::warn("insert stream to {} broke: {}", options_.replay_address, status.error_message());
  }
  return done;
}

}  // namespace hanabi::actor
