// Clients that a port others can reach meets, for the HTTP servers' tests: a connection that
// sends nothing (idle), and one that sends a request head a byte every 300 ms for as long as
// the server takes it (slow). GoogleTest-free.
#ifndef HANABI_SAD_TESTS_HTTP_CLIENTS_H_
#define HANABI_SAD_TESTS_HTTP_CLIENTS_H_

#include <string>
#include <thread>

#include "absl/synchronization/notification.h"

namespace hanabi::test_support {

// A TCP connection to 127.0.0.1:`port` (a 5 s receive timeout); -1 when it cannot connect.
int ConnectLoopback(int port);

class SlowHttpClient {
 public:
  explicit SlowHttpClient(int port, std::string path = "/status");
  ~SlowHttpClient();
  SlowHttpClient(const SlowHttpClient&) = delete;
  SlowHttpClient& operator=(const SlowHttpClient&) = delete;
  bool connected() const { return fd_ >= 0; }

 private:
  const int fd_;
  absl::Notification stop_;
  std::thread thread_;
};

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_HTTP_CLIENTS_H_
