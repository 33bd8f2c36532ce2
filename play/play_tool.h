// What the `play` command does, as a library: serve the page with a checkpoint's agent until
// stopped, or replay a saved game. play/play_main.cc maps flags to these.
#ifndef HANABI_SAD_PLAY_PLAY_TOOL_H_
#define HANABI_SAD_PLAY_PLAY_TOOL_H_

#include <atomic>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/rpc/grpc_security.h"

namespace hanabi::play {

struct PlayToolOptions {
  std::string checkpoint;  // file, or directory: its newest
  std::string address = "127.0.0.1:7290";
  std::string port_file;  // empty: none written
  std::string games_dir = "play-games";
  int64_t seed = 0;  // 0: random seeds
  int seat = 0;
  std::string name = "You";
  Security security;  // enabled: HTTPS and the viewer token

  // INVALID_ARGUMENT naming the flag that is wrong; FAILED_PRECONDITION for an address off
  // loopback without security (Security::CheckListen).
  absl::Status Validate() const;
};

// Loads the agent, serves until `stop` is set (SIGTERM / SIGINT), then returns OK. Errors:
// Validate's, ReadCheckpointPolicy's, PlayServer::Create's, the port file's.
absl::Status RunPlayTool(PlayToolOptions options, const std::atomic<bool>& stop);

// The report of `play --replay`: the saved game record at `path` replayed with the engine (its
// moves, cards on the fireworks and score), and, when `checkpoint` is set, that agent's score
// in every seat on the same deal. PlayRecord::Read's and Replay's errors.
absl::StatusOr<std::string> ReplayReport(const std::string& path, const std::string& checkpoint);

}  // namespace hanabi::play

#endif  // HANABI_SAD_PLAY_PLAY_TOOL_H_
