// A TCP proxy on 127.0.0.1 that delivers every byte a fixed delay after it arrived, both ways:
// a network with a round trip of twice the delay and no bandwidth limit, for the benches'
// figures over a slow link (replay_bench's "delayed" inserts).
#ifndef HANABI_BENCH_DELAYING_PROXY_H_
#define HANABI_BENCH_DELAYING_PROXY_H_

#include <deque>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace hanabi::bench {

class DelayingProxy {
 public:
  // Listens on a free port of 127.0.0.1 and forwards each connection it accepts to
  // 127.0.0.1:`target_port`. Errors: INVALID_ARGUMENT for a target port outside 1..65535 or a
  // negative delay; INTERNAL when the listening socket cannot be made (errno's text).
  static absl::StatusOr<std::unique_ptr<DelayingProxy>> Create(int target_port,
                                                               absl::Duration delay);
  // Closes every connection and joins every thread.
  ~DelayingProxy();
  DelayingProxy(const DelayingProxy&) = delete;
  DelayingProxy& operator=(const DelayingProxy&) = delete;

  int port() const { return port_; }

 private:
  struct Chunk {
    absl::Time due;
    std::string bytes;
  };
  struct Line {  // one direction of one connection
    absl::Mutex mu;
    std::deque<Chunk> chunks ABSL_GUARDED_BY(mu);
    bool closed ABSL_GUARDED_BY(mu) = false;
  };

  DelayingProxy(int listener, int port, int target_port, absl::Duration delay);
  void Accept();
  // Connects to the target; -1 when it refuses.
  int ConnectToTarget() const;
  // Reads `from` into `line`, each chunk due `delay_` later.
  void Read(int from, Line& line) const;
  // Writes what `line` holds to `to` when it is due; shuts `to` for writing at the end.
  static void Deliver(int to, Line& line);

  const int listener_;
  const int port_;
  const int target_port_;
  const absl::Duration delay_;
  absl::Mutex mu_;
  bool closing_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<int> sockets_ ABSL_GUARDED_BY(mu_);
  // Each connection's readers and deliverers: Accept adds them; the destructor joins them
  // after accept_thread_.
  std::vector<std::thread> threads_ ABSL_GUARDED_BY(mu_);
  std::thread accept_thread_;
};

}  // namespace hanabi::bench

#endif  // HANABI_BENCH_DELAYING_PROXY_H_
