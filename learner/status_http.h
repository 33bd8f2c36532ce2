// The learner's status over HTTP, for people, scripts and a Prometheus scrape:
//   GET /                 the dashboard (learner/dashboard_page.h): live charts drawn from
//                         /history and /status with dygraphs
//   GET /status           application/json, StatusJson (learner/status_format.h)
//   GET /metrics          text/plain; version=0.0.4, PrometheusText
//   GET /history?from=N   application/json, the run's metrics from record N on
//                         (MetricsWriter::HistoryJson); 404 when the learner keeps none
//   GET /dygraph.min.js, /dygraph.min.css   the charting library, read from Debian's
//                         libjs-dygraphs (kDygraphsDir); 404 naming the package when missing
//   GET /page_token.js    the dashboard's token script (common/http/page_token.h)
// and 404 for anything else. With HttpSecurity it serves HTTPS, and /status, /metrics and
// /history answer 401 without an accepted "Authorization: Bearer TOKEN" header and 403 for a
// token whose role may not read them (the page and its scripts hold no data and stay
// open). A request with a body over kMaxPayloadBytes gets 413 (the server takes only GETs).
// common/http/http_server.h serves it: the listening thread and a pool of kWorkers workers are
// owned by the object; the destructor stops and joins them.
#ifndef HANABI_SAD_LEARNER_STATUS_HTTP_H_
#define HANABI_SAD_LEARNER_STATUS_HTTP_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>

#include "absl/status/statusor.h"
#include "common/http/http_server.h"
#include "proto/learner_service.pb.h"

namespace hanabi::learner {

// Where Debian's libjs-dygraphs installs the charting library (deploy/setup.sh installs it).
inline constexpr char kDygraphsDir[] = "/usr/share/javascript/dygraphs";

class StatusHttpServer {
 public:
  // Workers serving connections at once (HttpServerOptions::workers).
  static constexpr int kWorkers = 8;
  // Bytes of request body accepted (413 beyond): the endpoints take no body at all.
  static constexpr size_t kMaxPayloadBytes = 64 * 1024;

  // Binds `address`, "host:port" ("[::1]:port" for IPv6; port 0 picks a free one), and starts
  // serving. `status` is called on a worker thread for each request, from several at once, so it
  // must be thread-safe (LearnerServiceImpl::Status() is), and what it refers to must outlive
  // the server.
  // `history` (same rules) gives /history's body for a first record index; an empty function
  // means no history (the learner has no run_dir).
  // Errors: INVALID_ARGUMENT when `address` is not host:port with a port in 0..65535;
  // UNAVAILABLE, naming the address, when it cannot be bound (in use, no such host).
  // INVALID_ARGUMENT also when the certificate or key of `security` cannot be loaded.
  static absl::StatusOr<std::unique_ptr<StatusHttpServer>> Create(
      const std::string& address, std::function<hanabi_sad::LearnerStatus()> status,
      std::function<std::string(int64_t from)> history, HttpSecurity security = {});

  // Stops accepting, waits for the requests in flight (at most about a second for an idle
  // keep-alive connection) and joins the threads.
  ~StatusHttpServer() = default;

  StatusHttpServer(const StatusHttpServer&) = delete;
  StatusHttpServer& operator=(const StatusHttpServer&) = delete;

  // The bound port (the one picked when the address said 0).
  int port() const { return server_->port(); }

 private:
  explicit StatusHttpServer(std::unique_ptr<HttpServer> server) : server_(std::move(server)) {}

  std::unique_ptr<HttpServer> server_;
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_STATUS_HTTP_H_
