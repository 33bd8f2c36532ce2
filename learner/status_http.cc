#include "learner/status_http.h"

#include <sys/socket.h>

#include <fstream>
#include <optional>
#include <sstream>
#include <thread>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/base/status_macros.h"
#include "common/rpc/host_port.h"
#include "httplib.h"
#include "learner/dashboard_page.h"
#include "learner/status_format.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

// Bound how long a slow or idle client holds a worker, and so how long the destructor waits.
constexpr time_t kIoTimeoutSeconds = 2;
constexpr time_t kKeepAliveSeconds = 1;

constexpr char kEndpoints[] =
    "the learner serves GET / (dashboard), /status (JSON), /metrics (Prometheus text) and "
    "/history (JSON)";

// The file's bytes; nullopt when it cannot be read.
std::optional<std::string> ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (in.bad()) return std::nullopt;
  return bytes.str();
}

// Serves one file of the charting library, or 404 naming the package that provides it.
void ServeDygraphs(const std::string& name, const char* content_type, httplib::Response& response) {
  const std::string path = absl::StrCat(kDygraphsDir, "/", name);
  if (std::optional<std::string> bytes = ReadFile(path)) {
    response.set_content(*std::move(bytes), content_type);
    // The library changes only with the Debian package; a reloaded dashboard need not refetch.
    response.set_header("Cache-Control", "max-age=3600");
    return;
  }
  response.status = 404;
  response.set_content(absl::StrCat("cannot read ", path,
                                    ": install Debian's libjs-dygraphs (deploy/setup.sh does)\n"),
                       "text/plain");
}

}  // namespace

class StatusHttpServer::Serving {
 public:
  Serving(std::function<hanabi_sad::LearnerStatus()> status,
          std::function<std::string(int64_t)> history, HttpSecurity security);
  ~Serving();

  // False when the TLS certificate or key did not load.
  bool valid() const { return server_->is_valid(); }

  // Binds; false when it cannot. Then Start() serves on a new thread.
  bool Bind(const HostPort& address);
  void Start();
  int port() const { return port_; }

 private:
  // The pre-routing handler: lets a request through (Unhandled) when it needs no token or
  // carries one, else answers 401.
  httplib::Server::HandlerResponse CheckCaller(const httplib::Request& request,
                                               httplib::Response& response) const;
  void AddRoutes();
  void ServeHistory(const httplib::Request& request, httplib::Response& response) const;
  void Serve();  // the listening thread's body

  const std::function<hanabi_sad::LearnerStatus()> status_;
  const std::function<std::string(int64_t)> history_;
  const HttpSecurity security_;
  std::unique_ptr<httplib::Server> server_;  // an httplib::SSLServer with TLS
  int port_ = 0;
  absl::Mutex mu_;
  bool serve_returned_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

StatusHttpServer::Serving::Serving(std::function<hanabi_sad::LearnerStatus()> status,
                                   std::function<std::string(int64_t)> history,
                                   HttpSecurity security)
    : status_(std::move(status)), history_(std::move(history)), security_(std::move(security)) {
  if (!security_.cert_file.empty()) {
    server_ = std::make_unique<httplib::SSLServer>(security_.cert_file.c_str(),
                                                   security_.key_file.c_str());
  } else {
    server_ = std::make_unique<httplib::Server>();
  }
  server_->set_pre_routing_handler(
      [this](const httplib::Request& request, httplib::Response& response) {
        return CheckCaller(request, response);
      });
  AddRoutes();
  // httplib's default sets SO_REUSEPORT, which lets a second server bind the same port and
  // silently take half the requests; SO_REUSEADDR only allows a quick restart.
  server_->set_socket_options([](int socket) {
    int yes = 1;
    setsockopt(socket, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  server_->new_task_queue = [] { return new httplib::ThreadPool(StatusHttpServer::kWorkers); };
  server_->set_payload_max_length(StatusHttpServer::kMaxPayloadBytes);
  server_->set_read_timeout(kIoTimeoutSeconds);
  server_->set_write_timeout(kIoTimeoutSeconds);
  server_->set_keep_alive_timeout(kKeepAliveSeconds);
}

httplib::Server::HandlerResponse StatusHttpServer::Serving::CheckCaller(
    const httplib::Request& request, httplib::Response& response) const {
  if (!security_.authorize || request.path == "/" || request.path == "/dygraph.min.js" ||
      request.path == "/dygraph.min.css") {
    return httplib::Server::HandlerResponse::Unhandled;
  }
  const absl::Status allowed = security_.authorize(request.get_header_value("Authorization"));
  if (allowed.ok()) return httplib::Server::HandlerResponse::Unhandled;
  if (absl::IsPermissionDenied(allowed)) {
    response.status = 403;
    response.set_content(absl::StrCat(allowed.message(), "\n"), "text/plain");
    return httplib::Server::HandlerResponse::Handled;
  }
  response.status = 401;
  response.set_header("WWW-Authenticate", "Bearer");
  response.set_content(
      absl::StrCat(allowed.message(),
                   ": a token is needed: send 'Authorization: Bearer TOKEN' (the dashboard: open "
                   "/#token=TOKEN)\n"),
      "text/plain");
  return httplib::Server::HandlerResponse::Handled;
}

void StatusHttpServer::Serving::AddRoutes() {
  server_->Get("/", [](const httplib::Request&, httplib::Response& response) {
    response.set_content(std::string(DashboardPage()), "text/html; charset=utf-8");
  });
  server_->Get("/history", [this](const httplib::Request& request, httplib::Response& response) {
    ServeHistory(request, response);
  });
  server_->Get("/dygraph.min.js", [](const httplib::Request&, httplib::Response& response) {
    ServeDygraphs("dygraph.min.js", "text/javascript", response);
  });
  server_->Get("/dygraph.min.css", [](const httplib::Request&, httplib::Response& response) {
    ServeDygraphs("dygraph.min.css", "text/css", response);
  });
  server_->Get("/status", [this](const httplib::Request&, httplib::Response& response) {
    response.set_content(StatusJson(status_()), "application/json");
  });
  server_->Get("/metrics", [this](const httplib::Request&, httplib::Response& response) {
    response.set_content(PrometheusText(status_()), "text/plain; version=0.0.4");
  });
  server_->set_error_handler([](const httplib::Request&, httplib::Response& response) {
    if (response.status != 404 || !response.body.empty()) return;
    response.set_content(absl::StrCat("not found; ", kEndpoints, "\n"), "text/plain");
  });
}

void StatusHttpServer::Serving::ServeHistory(const httplib::Request& request,
                                             httplib::Response& response) const {
  if (!history_) {
    response.status = 404;
    response.set_content("no history: the learner was started without learner.run_dir\n",
                         "text/plain");
    return;
  }
  int64_t from = 0;
  if (request.has_param("from") &&
      (!absl::SimpleAtoi(request.get_param_value("from"), &from) || from < 0)) {
    response.status = 400;
    response.set_content("from must be a record index (a number >= 0)\n", "text/plain");
    return;
  }
  response.set_content(history_(from), "application/json");
}

bool StatusHttpServer::Serving::Bind(const HostPort& address) {
  if (address.port == 0) {
    port_ = server_->bind_to_any_port(address.host);
    return port_ > 0;
  }
  port_ = address.port;
  return server_->bind_to_port(address.host, address.port);
}

void StatusHttpServer::Serving::Start() {
  thread_ = std::thread([this] { Serve(); });
}

void StatusHttpServer::Serving::Serve() {
  if (!server_->listen_after_bind()) {
    spdlog::error("status HTTP server on port {}: accept failed; no longer serving", port_);
  }
  absl::MutexLock lock(&mu_);
  serve_returned_ = true;
}

StatusHttpServer::Serving::~Serving() {
  if (!thread_.joinable()) return;  // never started
  {
    // httplib's stop() does nothing until the accept loop runs (is_running()), and 0.11 cannot
    // say when it starts, hence the short waits; a second stop() could close the socket twice,
    // so there is exactly one, unless the loop has already ended on its own.
    absl::MutexLock lock(&mu_);
    while (!serve_returned_ && !server_->is_running()) {
      mu_.AwaitWithTimeout(absl::Condition(&serve_returned_), absl::Milliseconds(1));
    }
    if (!serve_returned_) server_->stop();
  }
  thread_.join();
  spdlog::info("status HTTP server on port {} stopped", port_);
}

StatusHttpServer::StatusHttpServer(std::unique_ptr<Serving> serving)
    : serving_(std::move(serving)) {}

StatusHttpServer::~StatusHttpServer() = default;

int StatusHttpServer::port() const { return serving_->port(); }

absl::StatusOr<std::unique_ptr<StatusHttpServer>> StatusHttpServer::Create(
    const std::string& address, std::function<hanabi_sad::LearnerStatus()> status,
    std::function<std::string(int64_t from)> history, HttpSecurity security) {
  absl::StatusOr<HostPort> parsed = ParseHostPort(address);
  if (!parsed.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("status HTTP address ", parsed.status().message()));
  }
  const bool tls = !security.cert_file.empty();
  auto serving =
      std::make_unique<Serving>(std::move(status), std::move(history), std::move(security));
  if (!serving->valid()) {
    return absl::InvalidArgumentError(
        "the status HTTP server cannot load its TLS certificate and key");
  }
  if (!serving->Bind(*parsed)) {
    return absl::UnavailableError(absl::StrCat("cannot bind the status HTTP server to ", address,
                                               " (in use, or not this machine's?)"));
  }
  serving->Start();
  spdlog::info("status HTTP server listening on {}:{} ({}GET /, /status, /metrics, /history)",
               parsed->host, serving->port(), tls ? "HTTPS, " : "");
  return std::unique_ptr<StatusHttpServer>(new StatusHttpServer(std::move(serving)));
}

}  // namespace hanabi::learner
