// Streams an actor's finished episodes to the replay server over one InsertEpisodes stream,
// pipelined: up to `window` requests are in flight unacknowledged (a writer runs ahead of the
// reader of acknowledgements), so over a network the rate is not one request per round trip.
// Episodes wait in a bounded queue until the server acknowledges them; each acknowledgement is
// matched to the oldest unacknowledged episode by (actor_id, incarnation, sequence) (the server
// answers in order; a mismatch breaks the stream). Whatever was not acknowledged when a stream
// broke is resent, from the first unacknowledged on, after reconnecting (the server stores a resent
// episode once). While the server is unreachable the sender backs off
// (exponentially, capped at a second), says so in the log, and Send() blocks once the queue is
// full, which pauses acting until the server is back. A stream the server ended with nothing
// unacknowledged (idle for replay.insert_stream_idle_s) is opened again once there is an
// episode to send. A server that refuses the actor's token
// (UNAUTHENTICATED, PERMISSION_DENIED: retrying cannot mend it) stops the sender for good:
// Send() returns false and failure() says why.
#ifndef HANABI_SAD_ACTOR_EPISODE_SENDER_H_
#define HANABI_SAD_ACTOR_EPISODE_SENDER_H_

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "grpcpp/grpcpp.h"
#include "proto/replay_service.grpc.pb.h"

namespace hanabi::actor {

struct EpisodeSenderOptions {
  // The channel to the replay server (common/rpc/grpc_security.h's OpenChannel: its message
  // limit, TLS and the actor's token; an in-process one in tests). Required. gRPC reconnects it
  // while the sender backs off.
  std::shared_ptr<grpc::Channel> channel;
  std::string replay_address;  // names the server in the log
  int queue_episodes = 4096;
  // Episodes per InsertEpisodes request at most (and half of max_message_bytes).
  int max_batch_episodes = 256;
  // Requests in flight without an acknowledgement at most; 1 is stop-and-wait.
  int window = 8;
  int64_t max_message_bytes = 64 << 20;
  // When >= 0, a file (opened O_APPEND; the caller owns it) to which "actor_id incarnation
  // sequence digest" (the incarnation and common/wire/episode_digest.h's digest in hex) is
  // appended for every acknowledged episode, one write(2) per response: an audit of what the
  // replay server has promised to keep (actor.acknowledged_log).
  int acknowledged_log_fd = -1;
  // Sent with every stream (common/wire/insert_stream_owner.h: ACTOR_ID#INCARNATION), so the
  // replay server ends this process's older stream when it opens a new one; empty: none.
  std::string owner;
  // Between reconnects while the server is away: short, so that a restarted replay server has
  // the actors back within a second or two (the channel's own reconnect back-off is capped at
  // a second too, common/rpc/grpc_security.h).
  absl::Duration min_backoff = absl::Milliseconds(100);
  absl::Duration max_backoff = absl::Seconds(1);
};

class EpisodeSender {
 public:
  explicit EpisodeSender(const EpisodeSenderOptions& options);
  ~EpisodeSender();  // Stop(absl::ZeroDuration()) if not stopped

  // Queues an episode; blocks while the queue is full. False once stopping or failed.
  bool Send(hanabi_sad::Episode episode);

  // OK, or FAILED_PRECONDITION with the server's refusal once it refused the token.
  absl::Status failure() const;

  // While paused, nothing more is written (requests in flight are still acknowledged); the
  // actor pauses its sender while its exploration slot's lease has ended.
  void SetPaused(bool paused);

  // Stops accepting, sends what is queued for up to `deadline`, then cancels and joins.
  // Returns the number of episodes left unsent.
  int64_t Stop(absl::Duration deadline);

  struct Stats {
    int64_t acknowledged = 0;
    int64_t requests = 0;  // InsertEpisodes requests written
    int64_t rejected = 0;  // refused by the server's validation (logged)
    int64_t resent = 0;    // sent again after a broken stream
    int64_t queued = 0;    // waiting for acknowledgement
    int64_t reconnects = 0;
    int64_t waiting_senders = 0;  // Send calls waiting for room in a full queue
    bool connected = false;
  };
  Stats stats() const;
  // Milliseconds from writing each acknowledged request to its answer, the latest
  // kKeptLatencies of them, oldest first (actor_swarm's acknowledgement latency).
  std::vector<double> AckLatenciesMs() const;
  static constexpr size_t kKeptLatencies = 4096;

 private:
  using Stream = grpc::ClientReaderWriter<hanabi_sad::InsertEpisodesRequest,
                                          hanabi_sad::InsertEpisodesResponse>;
  void Loop();
  enum class StreamEnd {
    kDone,            // stopped, or refused for good: nothing more to do
    kNothingPending,  // it was up and ended with nothing unacknowledged: reopen when needed
    kBroken,          // back off, then reconnect
  };
  // One stream's life: sends batches until it breaks or stopping is done.
  StreamEnd RunStream(hanabi_sad::ReplayService::Stub& stub);
  // The stream's writer (on the calling thread) and its reader of acknowledgements. A failed
  // write or read means the call is over, which the other sees by itself (`broken_` wakes a
  // waiting writer); only an answer out of order cancels the call (TryCancel), which would
  // otherwise go on.
  void WriteRequests(Stream& stream);
  void ReadAcknowledgements(Stream& stream, grpc::ClientContext& context);
  // Why `response` does not answer the oldest request in flight, episode by episode; empty
  // when it does.
  std::string Mismatch(const hanabi_sad::InsertEpisodesResponse& response) const
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Takes the answered request's episodes off the queue, counting and logging each result.
  void Acknowledge(const hanabi_sad::InsertEpisodesResponse& response)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const EpisodeSenderOptions options_;
  mutable absl::Mutex mu_;
  std::deque<hanabi_sad::Episode> queue_ ABSL_GUARDED_BY(mu_);  // front: oldest unacknowledged
  // Of the current stream: queue_[0, sent_) were written and await acknowledgement, in
  // requests of the sizes in in_flight_ (oldest first).
  size_t sent_ ABSL_GUARDED_BY(mu_) = 0;
  struct InFlight {
    int episodes;
    absl::Time written;
  };
  std::deque<InFlight> in_flight_ ABSL_GUARDED_BY(mu_);
  std::deque<double> ack_latencies_ms_ ABSL_GUARDED_BY(mu_);
  bool broken_ ABSL_GUARDED_BY(mu_) = false;  // the current stream failed
  bool answered_ ABSL_GUARDED_BY(mu_) = false;  // the current stream got a response
  bool paused_ ABSL_GUARDED_BY(mu_) = false;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  bool abandon_ ABSL_GUARDED_BY(mu_) = false;  // the stop deadline passed, or refused
  absl::Status failure_ ABSL_GUARDED_BY(mu_);
  grpc::ClientContext* context_ ABSL_GUARDED_BY(mu_) = nullptr;
  Stats stats_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;
};

}  // namespace hanabi::actor

#endif  // HANABI_SAD_ACTOR_EPISODE_SENDER_H_
