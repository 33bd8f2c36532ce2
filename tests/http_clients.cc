#include "tests/http_clients.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"

namespace hanabi::test_support {

int ConnectLoopback(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) != 0) {
    ::close(fd);
    return -1;
  }
  timeval timeout{5, 0};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  return fd;
}

SlowHttpClient::SlowHttpClient(int port, std::string path) : fd_(ConnectLoopback(port)) {
  thread_ = std::thread([this, path = std::move(path)] {
    const std::string head = absl::StrCat("GET ", path, " HTTP/1.1\r\nHost: x\r\nX-Padding: ");
    for (size_t i = 0; fd_ >= 0 && !stop_.HasBeenNotified(); ++i) {
      const char c = i < head.size() ? head[i] : 'a';
      if (::send(fd_, &c, 1, MSG_NOSIGNAL) != 1) break;
      stop_.WaitForNotificationWithTimeout(absl::Milliseconds(300));
    }
  });
}

SlowHttpClient::~SlowHttpClient() {
  stop_.Notify();
  thread_.join();
  if (fd_ >= 0) ::close(fd_);
}

}  // namespace hanabi::test_support
