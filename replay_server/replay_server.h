// The replay server's life cycle: restore the checkpoint and the write-ahead log over it (and
// fold the log into a new checkpoint), serve ReplayService and the standard gRPC health
// service, log a stats line and checkpoint periodically, and shut down cleanly (stop
// accepting, cancel streams, final checkpoint).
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
#include "replay_server/replay_buffer.h"
#include "replay_server/replay_service.h"
#include "replay_server/write_ahead_log.h"

namespace hanabi::replay {

class ReplayServer {
 public:
  // Validates the config, restores replay.checkpoint_path when it exists, and starts serving
  // on replay.listen_address (port 0 picks a free port; see port()). A corrupt or mismatched
  // checkpoint or write-ahead log (a torn tail of the log is dropped, and logged) is an error
  // and nothing is started (DATA_LOSS / FAILED_PRECONDITION); so is an
  // address that cannot be bound (UNAVAILABLE), and one refused by `security` (TLS and tokens;
  // FAILED_PRECONDITION / NOT_FOUND as Security::ServerCredentials).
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

  // The string a checkpoint is tagged with: the game it holds episodes of.
  static std::string Fingerprint(const hanabi_sad::RunConfig& config);
  // The buffer options of the config's replay section.
  static ReplayBufferOptions BufferOptions(const hanabi_sad::RunConfig& config);
  // What a starting server holds: restores replay.checkpoint_path and the write-ahead log over
  // it into the empty `buffer` (a torn tail of the log is cut off, and logged). Returns the
  // number of log segments read. Errors as Create's.
  static absl::StatusOr<int64_t> Restore(const hanabi_sad::RunConfig& config, ReplayBuffer* buffer);

 private:
  ReplayServer(const hanabi_sad::RunConfig& config, Security security);
  void BackgroundLoop();
  absl::Status Checkpoint();

  const hanabi_sad::RunConfig config_;
  Security security_;
  std::unique_ptr<ReplayBuffer> buffer_;
  std::unique_ptr<WriteAheadLog> wal_;  // null without one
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
