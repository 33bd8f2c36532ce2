// The replay server's life cycle: take its store (replay_store.h: the checkpoint, the
// write-ahead log and the lock beside them) and restore it, serve ReplayService and the
// standard gRPC health service, log a stats line and checkpoint periodically, and shut down
// cleanly (stop accepting, cancel streams, final checkpoint).
#ifndef HANABI_SAD_REPLAY_SERVER_REPLAY_SERVER_H_
#define HANABI_SAD_REPLAY_SERVER_REPLAY_SERVER_H_

#include <memory>
#include <string>
#include <thread>
#include <utility>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/rpc/grpc_security.h"
#include "grpcpp/grpcpp.h"
#include "proto/run_config.pb.h"
#include "replay_server/replay_service.h"
#include "replay_server/storage/replay_buffer.h"
#include "replay_server/storage/replay_store.h"

namespace hanabi::replay {

class ReplayServer {
 public:
  // Validates the config, takes and restores the store at replay.checkpoint_path when there is
  // one, and starts serving on replay.listen_address (port 0 picks a free port; see port()). A
  // store another server holds, a corrupt or mismatched checkpoint or write-ahead log (a torn
  // tail of the log is dropped, and logged) or one holding episodes of another game is an
  // error and nothing is started (FAILED_PRECONDITION / DATA_LOSS); so is an address that
  // cannot be bound (UNAVAILABLE), and one refused by `security` (TLS and tokens;
  // FAILED_PRECONDITION / NOT_FOUND as Security::ServerCredentials); so is a replay.max_bytes
  // below the largest episode of the run's game (INVALID_ARGUMENT).
  static absl::StatusOr<std::unique_ptr<ReplayServer>> Create(const hanabi_sad::RunConfig& config,
                                                              Security security = Security());

  ~ReplayServer();

  int port() const { return port_; }
  // A channel to this server inside the process (no socket, no credentials: the calls carry
  // no token), with the run's message limits. For tests.
  std::shared_ptr<grpc::Channel> InProcessChannel() const;
  ReplayBuffer& buffer() { return *buffer_; }

  // Stops accepting, ends open streams with CANCELLED, joins the background thread and writes
  // the final checkpoint. Idempotent; the destructor calls it.
  absl::Status Shutdown();

  // OK while the server can keep its promises; once its store broke (the write-ahead log's
  // fsync failed, or a record cut short could not be cut away) why, and it acknowledges
  // nothing more: its health service then answers NOT_SERVING, the main stops it, and a
  // restart reads back what is on disk.
  absl::Status failure();

  // The string a checkpoint is tagged with: the game it holds episodes of.
  static std::string Fingerprint(const hanabi_sad::RunConfig& config);
  // The buffer options of the config's replay section.
  static ReplayBufferOptions BufferOptions(const hanabi_sad::RunConfig& config);
  // The options of the config's store (replay.checkpoint_path); `read_only` for an audit.
  static absl::StatusOr<ReplayStoreOptions> StoreOptions(const hanabi_sad::RunConfig& config,
                                                         bool read_only);
  // What a starting server would hold, read into the empty `buffer` without changing anything
  // on disk (replay_server --list_episodes): the store opened read-only. Errors as Create's.
  static absl::Status List(const hanabi_sad::RunConfig& config, ReplayBuffer* buffer);

 private:
  ReplayServer(const hanabi_sad::RunConfig& config, Security security);
  void BackgroundLoop();
  // Restores the store into the buffer, logging what it did.
  static absl::Status Restore(ReplayStore& store, ReplayBuffer* buffer, const std::string& path);
  absl::Status Checkpoint();

  const hanabi_sad::RunConfig config_;
  Security security_;
  std::unique_ptr<ReplayBuffer> buffer_;
  std::unique_ptr<ReplayStore> store_;  // null without replay.checkpoint_path
  std::unique_ptr<ReplayServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  absl::Mutex mu_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  bool stopped_ = false;
  std::thread background_;
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_REPLAY_SERVER_H_
