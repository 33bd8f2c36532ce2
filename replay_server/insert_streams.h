// The replay server's InsertEpisodes streams (proto/replay_service.proto), as gRPC callback
// reactors: a stream holds no thread of its own, so thousands of actors cost thousands of small
// objects, not thousands of threads. Each stream's requests are processed in order, one at a
// time, on a small pool of workers (validation, the buffer's insert, which may wait on the rate
// limiter, and the write-ahead log); their acknowledgements wait for the log's fsync in the
// committer, one fdatasync for every request logged meanwhile, of every stream (a group commit,
// so a stream's next request is read and logged while the previous one waits for its fsync).
//
// Streams are bounded, none for good:
//   - at most InsertStreamQuota() open at once (replay.max_insert_streams, or sized by the
//     open-file limit), and max_insert_streams_per_connection on one connection
//     (RESOURCE_EXHAUSTED beyond, which the actor retries);
//   - a stream that sends nothing for replay.insert_stream_idle_s with nothing of it in
//     progress ends (cancelled: the client sees CANCELLED), so idle or abandoned streams never
//     hold the quota;
//   - a stream whose actor process (its actor_id and incarnation, the call's
//     kInsertStreamOwnerMetadata, common/wire/insert_stream_owner.h) opens a newer one ends at
//     once (cancelled): its actor reconnected, so it is half-open or dead.
//
// Thread-safe. Start runs on gRPC's threads; the reactors, the workers and the committer
// (which also ends idle streams) on their own; BeginShutdown ends every stream with CANCELLED,
// and the destructor joins the threads (after the server's Shutdown, once no stream is left).
#ifndef HANABI_SAD_REPLAY_SERVER_INSERT_STREAMS_H_
#define HANABI_SAD_REPLAY_SERVER_INSERT_STREAMS_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "proto/replay_service.grpc.pb.h"
#include "replay_server/storage/replay_buffer.h"
#include "replay_server/storage/replay_store.h"

namespace hanabi::replay {

class InsertStream;

class InsertStreams {
 public:
  // `buffer`, `store` (null: none) and `check_caller` must outlive this. `check_caller` checks
  // a call's token for InsertEpisodes (the service's roles).
  InsertStreams(const hanabi_sad::RunConfig& config, const GameShape& shape, ReplayBuffer* buffer,
                ReplayStore* store,
                std::function<grpc::Status(const grpc::ServerContextBase&)> check_caller);
  ~InsertStreams();
  InsertStreams(const InsertStreams&) = delete;
  InsertStreams& operator=(const InsertStreams&) = delete;

  // A new stream's reactor (the InsertEpisodes method's answer to gRPC): refused at once
  // (Finish) when the caller, the shutdown or a quota says so.
  grpc::ServerBidiReactor<hanabi_sad::InsertEpisodesRequest, hanabi_sad::InsertEpisodesResponse>*
  Start(grpc::CallbackServerContext* context);

  // Ends every stream with CANCELLED and refuses new ones; a stream in the middle of a request
  // ends once it is done with it.
  void BeginShutdown();
  // Waits (until `deadline`) for every stream to have finished, its status sent (OnDone).
  void AwaitEnded(absl::Time deadline);

  // The most insert streams open at once: replay.max_insert_streams, or when 0 half the
  // process's open-file limit (raised at start), within [64, 16384].
  static int64_t InsertStreamQuota(const hanabi_sad::ReplayConfig& replay);

  struct Stats {
    int64_t open = 0;
    int64_t idled = 0;
    int64_t replaced = 0;
  };
  Stats stats() const;

 private:
  friend class InsertStream;
  // A response waiting for its records' fsync, in the order its stream logged them.
  struct Commit {
    std::shared_ptr<InsertStream> stream;
    uint64_t ticket = 0;  // 0: nothing of it logged (every episode refused)
    hanabi_sad::InsertEpisodesResponse response;
  };

  // Registers `stream`; the refusal when a quota or the shutdown says no. A stream of the same
  // owner is asked to end (replaced).
  grpc::Status Track(const std::shared_ptr<InsertStream>& stream);
  void Untrack(InsertStream* stream);
  // A tracked stream's OnDone: its status is out.
  void Done();
  // Hands the stream's request to the workers.
  void Submit(std::shared_ptr<InsertStream> stream);
  void Work();
  // Queues a response for the committer.
  void Commit(Commit commit);
  // The committer: fsyncs what was logged, hands the responses back in order, and ends the
  // streams idle for too long.
  void CommitLoop();
  void EndIdleStreams(absl::Time now);
  // Validates one episode of `stream`'s request and stores it (waiting while the rate limiter
  // holds inserts back), and logs it when there is a store; its outcome goes in `result`, its
  // log ticket into `ticket` (the largest so far). An episode refused by validation is OK with
  // the error in `result`; a status that is not OK ends the stream (cancelled, shutting down,
  // a store that failed).
  grpc::Status InsertOne(const InsertStream& stream, hanabi_sad::Episode episode,
                         hanabi_sad::InsertResult* result, uint64_t* ticket);

  const hanabi_sad::RunConfig config_;
  const GameShape shape_;
  ReplayBuffer* const buffer_;
  ReplayStore* const store_;
  const std::function<grpc::Status(const grpc::ServerContextBase&)> check_caller_;
  const int64_t quota_;
  const absl::Duration idle_;
  std::atomic<bool> shutting_down_{false};

  mutable absl::Mutex mu_;  // the streams
  std::map<InsertStream*, std::shared_ptr<InsertStream>> streams_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, int> per_peer_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, InsertStream*> owners_ ABSL_GUARDED_BY(mu_);
  int64_t alive_ ABSL_GUARDED_BY(mu_) = 0;  // tracked streams whose OnDone has not run
  int64_t idled_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t replaced_ ABSL_GUARDED_BY(mu_) = 0;

  absl::Mutex work_mu_;
  std::deque<std::shared_ptr<InsertStream>> work_ ABSL_GUARDED_BY(work_mu_);
  std::deque<struct Commit> commits_ ABSL_GUARDED_BY(work_mu_);
  bool stopping_ ABSL_GUARDED_BY(work_mu_) = false;

  std::vector<std::thread> workers_;
  std::thread committer_;
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_INSERT_STREAMS_H_
