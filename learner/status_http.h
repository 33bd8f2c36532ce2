// The learner's status over HTTP, for people, scripts and a Prometheus scrape:
//   GET /status   application/json, StatusJson (learner/status_format.h)
//   GET /metrics  text/plain; version=0.0.4, PrometheusText
// and 404 for anything else. The listening thread and a small pool of cpp-httplib workers are
// owned by the object; the destructor stops and joins them.
#ifndef HANABI_SAD_LEARNER_STATUS_HTTP_H_
#define HANABI_SAD_LEARNER_STATUS_HTTP_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "proto/learner_service.pb.h"

namespace hanabi::learner {

class StatusHttpServer {
 public:
  // Binds `address`, "host:port" ("[::1]:port" for IPv6; port 0 picks a free one), and starts
  // serving. `status` is called on a worker thread for each request, from several at once, so it
  // must be thread-safe (LearnerServiceImpl::Status() is), and what it refers to must outlive
  // the server.
  // Errors: INVALID_ARGUMENT when `address` is not host:port with a port in 0..65535;
  // UNAVAILABLE, naming the address, when it cannot be bound (in use, no such host).
  static absl::StatusOr<std::unique_ptr<StatusHttpServer>> Create(
      const std::string& address, std::function<hanabi_sad::LearnerStatus()> status);

  // Stops accepting, waits for the requests in flight (at most about a second for an idle
  // keep-alive connection) and joins the threads.
  ~StatusHttpServer();

  StatusHttpServer(const StatusHttpServer&) = delete;
  StatusHttpServer& operator=(const StatusHttpServer&) = delete;

  // The bound port (the one picked when the address said 0).
  int port() const;

 private:
  // cpp-httplib's server and the listening thread. Kept out of this header: Debian's httplib.h
  // brings OpenSSL's headers and build defines to every file that includes it.
  class Serving;
  explicit StatusHttpServer(std::unique_ptr<Serving> serving);

  std::unique_ptr<Serving> serving_;
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_STATUS_HTTP_H_
