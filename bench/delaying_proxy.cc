#include "bench/delaying_proxy.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"

namespace hanabi::bench {
namespace {

sockaddr_in Loopback(int port) {
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  return addr;
}

}  // namespace

absl::StatusOr<std::unique_ptr<DelayingProxy>> DelayingProxy::Create(int target_port,
                                                                     absl::Duration delay) {
  if (target_port < 1 || target_port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("delaying proxy: target port ", target_port, " is not in 1..65535"));
  }
  if (delay < absl::ZeroDuration()) {
    return absl::InvalidArgumentError(
        absl::StrCat("delaying proxy: the delay ", absl::FormatDuration(delay), " is negative"));
  }
  const int listener = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr = Loopback(0);
  socklen_t len = sizeof(addr);
  if (listener < 0 || bind(listener, reinterpret_cast<sockaddr*>(&addr), len) != 0 ||
      listen(listener, 16) != 0 ||
      getsockname(listener, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    const std::string error = std::strerror(errno);
    if (listener >= 0) close(listener);
    return absl::InternalError(absl::StrCat("delaying proxy: cannot listen on 127.0.0.1: ", error));
  }
  return std::unique_ptr<DelayingProxy>(
      new DelayingProxy(listener, ntohs(addr.sin_port), target_port, delay));
}

DelayingProxy::DelayingProxy(int listener, int port, int target_port, absl::Duration delay)
    : listener_(listener),
      port_(port),
      target_port_(target_port),
      delay_(delay),
      accept_thread_([this] { Accept(); }) {}

DelayingProxy::~DelayingProxy() {
  {
    absl::MutexLock lock(&mu_);
    closing_ = true;
    for (int fd : sockets_) shutdown(fd, SHUT_RDWR);
  }
  shutdown(listener_, SHUT_RDWR);
  accept_thread_.join();  // Accept returns once the listener is shut: nothing is added after
  close(listener_);
  std::vector<std::thread> threads;
  std::vector<int> sockets;
  {
    absl::MutexLock lock(&mu_);
    threads.swap(threads_);
    sockets.swap(sockets_);
  }
  for (std::thread& t : threads) t.join();
  for (int fd : sockets) close(fd);
}

int DelayingProxy::ConnectToTarget() const {
  const int server = socket(AF_INET, SOCK_STREAM, 0);
  const sockaddr_in addr = Loopback(target_port_);
  if (server < 0 || connect(server, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) != 0) {
    if (server >= 0) close(server);
    return -1;
  }
  return server;
}

void DelayingProxy::Accept() {
  while (true) {
    const int client = accept(listener_, nullptr, nullptr);
    if (client < 0) return;
    const int server = ConnectToTarget();
    if (server < 0) {
      close(client);
      continue;
    }
    for (int fd : {client, server}) {
      int one = 1;
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
    }
    absl::MutexLock lock(&mu_);
    if (closing_) {
      close(client);
      close(server);
      return;
    }
    sockets_.push_back(client);
    sockets_.push_back(server);
    for (const auto& [source, sink] : {std::pair{client, server}, std::pair{server, client}}) {
      // Copies: C++17 lambdas cannot capture structured bindings.
      const int from = source, to = sink;
      auto line = std::make_shared<Line>();
      threads_.emplace_back([this, from, line] { Read(from, *line); });
      threads_.emplace_back([to, line] { Deliver(to, *line); });
    }
  }
}

void DelayingProxy::Read(int from, Line& line) const {
  char buffer[1 << 16];
  while (true) {
    const ssize_t n = read(from, buffer, sizeof(buffer));
    absl::MutexLock lock(&line.mu);
    if (n <= 0) {
      line.closed = true;
      return;
    }
    line.chunks.push_back({absl::Now() + delay_, std::string(buffer, n)});
  }
}

void DelayingProxy::Deliver(int to, Line& line) {
  while (true) {
    Chunk chunk;
    {
      absl::MutexLock lock(&line.mu);
      auto ready = [&line]() ABSL_SHARED_LOCKS_REQUIRED(line.mu) {
        return line.closed || !line.chunks.empty();
      };
      line.mu.Await(absl::Condition(&ready));
      if (line.chunks.empty()) {
        shutdown(to, SHUT_WR);
        return;
      }
      chunk = std::move(line.chunks.front());
      line.chunks.pop_front();
    }
    absl::SleepFor(chunk.due - absl::Now());
    for (size_t done = 0; done < chunk.bytes.size();) {
      const ssize_t n =
          send(to, chunk.bytes.data() + done, chunk.bytes.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return;
      done += static_cast<size_t>(n);
    }
  }
}

}  // namespace hanabi::bench
