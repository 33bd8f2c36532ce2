// Streams an actor's finished episodes to the replay server over one InsertEpisodes stream.
// Episodes wait in a bounded queue until the server acknowledges them; whatever was not
// acknowledged when a stream broke is resent after reconnecting (the server stores a resent
// (actor_id, sequence) once). While the server is unreachable the sender backs off
// (exponentially, capped), says so in the log, and Send() blocks once the queue is full, which
// pauses acting until the server is back.
#ifndef HANABI_SAD_ACTOR_EPISODE_SENDER_H_
#define HANABI_SAD_ACTOR_EPISODE_SENDER_H_

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <thread>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "grpcpp/grpcpp.h"
#include "proto/replay_service.grpc.pb.h"

namespace hanabi::actor {

struct EpisodeSenderOptions {
  std::string replay_address;
  // TLS and the actor's token (common/grpc_security.h); null: plain.
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  int queue_episodes = 4096;
  // Episodes per InsertEpisodes request at most (and about 4 MB).
  int max_batch_episodes = 256;
  int64_t max_message_bytes = 64 << 20;
  absl::Duration min_backoff = absl::Milliseconds(100);
  absl::Duration max_backoff = absl::Seconds(5);
};

class EpisodeSender {
 public:
  explicit EpisodeSender(const EpisodeSenderOptions& options);
  ~EpisodeSender();  // Stop(absl::ZeroDuration()) if not stopped

  // Queues an episode; blocks while the queue is full. False once stopping.
  bool Send(hanabi_sad::Episode episode);

  // Stops accepting, sends what is queued for up to `deadline`, then cancels and joins.
  // Returns the number of episodes left unsent.
  int64_t Stop(absl::Duration deadline);

  struct Stats {
    int64_t acknowledged = 0;
    int64_t rejected = 0;  // refused by the server's validation (logged)
    int64_t resent = 0;    // sent again after a broken stream
    int64_t queued = 0;    // waiting for acknowledgement
    int64_t reconnects = 0;
    bool connected = false;
  };
  Stats stats() const;

 private:
  void Loop();
  // One stream's life: sends batches until it breaks or stopping is done. True if it ended
  // because there is nothing left to do.
  bool RunStream(hanabi_sad::ReplayService::Stub& stub);

  const EpisodeSenderOptions options_;
  mutable absl::Mutex mu_;
  std::deque<hanabi_sad::Episode> queue_ ABSL_GUARDED_BY(mu_);  // front: oldest unacknowledged
  int64_t in_flight_ ABSL_GUARDED_BY(mu_) = 0;  // the front episodes of the current request
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  bool abandon_ ABSL_GUARDED_BY(mu_) = false;  // the stop deadline passed
  grpc::ClientContext* context_ ABSL_GUARDED_BY(mu_) = nullptr;
  Stats stats_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;
};

}  // namespace hanabi::actor

#endif  // HANABI_SAD_ACTOR_EPISODE_SENDER_H_
