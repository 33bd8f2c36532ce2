#include "common/http/http_server.h"

#include <sys/socket.h>

#include <thread>
#include <utility>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/rpc/host_port.h"
#include "httplib.h"
#include "spdlog/spdlog.h"

namespace hanabi {
namespace {

// Bound how long a slow or idle client holds a worker, and so how long the destructor waits.
constexpr time_t kIoTimeoutSeconds = 2;
constexpr time_t kKeepAliveSeconds = 1;

void Answer(const HttpResponse& answer, httplib::Response& response) {
  response.status = answer.status;
  for (const auto& [name, value] : answer.headers) response.set_header(name, value);
  response.set_content(answer.body, answer.content_type);
}

}  // namespace

class HttpServer::Serving {
 public:
  explicit Serving(HttpServerOptions options);
  ~Serving();

  // False when the TLS certificate or key did not load.
  bool valid() const { return server_->is_valid(); }

  // Binds; false when it cannot. Then Start() serves on a new thread.
  bool Bind(const HostPort& address);
  void Start();
  int port() const { return port_; }

 private:
  // The pre-routing handler: lets a request through (Unhandled) when its route is open or it
  // carries an accepted token, else answers 401 or 403.
  httplib::Server::HandlerResponse CheckCaller(const httplib::Request& request,
                                               httplib::Response& response) const;
  void AddRoutes();
  void Serve();  // the listening thread's body

  const HttpServerOptions options_;
  std::unique_ptr<httplib::Server> server_;  // an httplib::SSLServer with TLS
  int port_ = 0;
  absl::Mutex mu_;
  bool serve_returned_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

HttpServer::Serving::Serving(HttpServerOptions options) : options_(std::move(options)) {
  const HttpSecurity& security = options_.security;
  if (!security.cert_file.empty()) {
    server_ =
        std::make_unique<httplib::SSLServer>(security.cert_file.c_str(), security.key_file.c_str());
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
  const int workers = options_.workers;
  server_->new_task_queue = [workers] { return new httplib::ThreadPool(workers); };
  server_->set_payload_max_length(options_.max_payload_bytes);
  server_->set_read_timeout(kIoTimeoutSeconds);
  server_->set_write_timeout(kIoTimeoutSeconds);
  server_->set_keep_alive_timeout(kKeepAliveSeconds);
}

httplib::Server::HandlerResponse HttpServer::Serving::CheckCaller(
    const httplib::Request& request, httplib::Response& response) const {
  if (!options_.security.authorize) return httplib::Server::HandlerResponse::Unhandled;
  for (const HttpRoute& route : options_.routes) {
    if (route.open && route.path == request.path) {
      return httplib::Server::HandlerResponse::Unhandled;
    }
  }
  const absl::Status allowed =
      options_.security.authorize(request.get_header_value("Authorization"));
  if (allowed.ok()) return httplib::Server::HandlerResponse::Unhandled;
  if (absl::IsPermissionDenied(allowed)) {
    Answer(HttpResponse::Text(403, absl::StrCat(allowed.message(), "\n")), response);
    return httplib::Server::HandlerResponse::Handled;
  }
  HttpResponse refusal = HttpResponse::Text(
      401,
      absl::StrCat(allowed.message(), ": a token is needed: send 'Authorization: Bearer TOKEN'",
                   options_.token_hint.empty() ? "" : " (", options_.token_hint,
                   options_.token_hint.empty() ? "" : ")", "\n"));
  refusal.headers.emplace_back("WWW-Authenticate", "Bearer");
  Answer(refusal, response);
  return httplib::Server::HandlerResponse::Handled;
}

void HttpServer::Serving::AddRoutes() {
  for (const HttpRoute& route : options_.routes) {
    auto handler = [&route](const httplib::Request& request, httplib::Response& response) {
      HttpRequest asked;
      asked.path = request.path;
      for (const auto& [name, value] : request.params) asked.params.emplace(name, value);
      asked.body = request.body;
      Answer(route.handler(asked), response);
    };
    // httplib takes a regular expression: the route's path is exact.
    const std::string pattern = absl::StrReplaceAll(route.path, {{".", "\\."}});
    if (route.method == HttpRoute::Method::kGet) {
      server_->Get(pattern, handler);
    } else {
      server_->Post(pattern, handler);
    }
  }
  server_->set_error_handler([this](const httplib::Request&, httplib::Response& response) {
    if (response.status != 404 || !response.body.empty()) return;
    response.set_content(absl::StrCat("not found; ", options_.endpoints, "\n"), "text/plain");
  });
}

bool HttpServer::Serving::Bind(const HostPort& address) {
  if (address.port == 0) {
    port_ = server_->bind_to_any_port(address.host);
    return port_ > 0;
  }
  port_ = address.port;
  return server_->bind_to_port(address.host, address.port);
}

void HttpServer::Serving::Start() {
  thread_ = std::thread([this] { Serve(); });
}

void HttpServer::Serving::Serve() {
  if (!server_->listen_after_bind()) {
    spdlog::error("{} on port {}: accept failed; no longer serving", options_.name, port_);
  }
  absl::MutexLock lock(&mu_);
  serve_returned_ = true;
}

HttpServer::Serving::~Serving() {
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
  spdlog::info("{} on port {} stopped", options_.name, port_);
}

HttpServer::HttpServer(std::unique_ptr<Serving> serving) : serving_(std::move(serving)) {}

HttpServer::~HttpServer() = default;

int HttpServer::port() const { return serving_->port(); }

absl::StatusOr<std::unique_ptr<HttpServer>> HttpServer::Create(HttpServerOptions options) {
  absl::StatusOr<HostPort> parsed = ParseHostPort(options.address);
  if (!parsed.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(options.name, " address ", parsed.status().message()));
  }
  const std::string name = options.name;
  const std::string address = options.address;
  auto serving = std::make_unique<Serving>(std::move(options));
  if (!serving->valid()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the ", name, " cannot load its TLS certificate and key"));
  }
  if (!serving->Bind(*parsed)) {
    return absl::UnavailableError(absl::StrCat("cannot bind the ", name, " to ", address,
                                               " (in use, or not this machine's?)"));
  }
  serving->Start();
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(serving)));
}

}  // namespace hanabi
