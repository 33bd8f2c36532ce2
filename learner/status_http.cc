#include "learner/status_http.h"

#include <fstream>
#include <optional>
#include <sstream>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/http/page_token.h"
#include "common/rpc/host_port.h"
#include "learner/dashboard_page.h"
#include "learner/status_format.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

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
HttpResponse ServeDygraphs(const std::string& name, const char* content_type) {
  const std::string path = absl::StrCat(kDygraphsDir, "/", name);
  if (std::optional<std::string> bytes = ReadFile(path)) {
    // The library changes only with the Debian package; a reloaded dashboard need not refetch.
    return {200, content_type, *std::move(bytes), {{"Cache-Control", "max-age=3600"}}};
  }
  return HttpResponse::Text(
      404, absl::StrCat("cannot read ", path,
                        ": install Debian's libjs-dygraphs (deploy/setup.sh does)\n"));
}

HttpResponse ServeHistory(const std::function<std::string(int64_t)>& history,
                          const HttpRequest& request) {
  if (!history) {
    return HttpResponse::Text(404, "no history: the learner was started without learner.run_dir\n");
  }
  int64_t from = 0;
  if (auto it = request.params.find("from");
      it != request.params.end() && (!absl::SimpleAtoi(it->second, &from) || from < 0)) {
    return HttpResponse::Text(400, "from must be a record index (a number >= 0)\n");
  }
  return {200, "application/json", history(from), {}};
}

std::vector<HttpRoute> Routes(std::function<hanabi_sad::LearnerStatus()> status,
                              std::function<std::string(int64_t)> history) {
  using Method = HttpRoute::Method;
  return {
      PageTokenRoute(),
      {Method::kGet, "/", /*open=*/true,
       [](const HttpRequest&) -> HttpResponse {
         return {200, "text/html; charset=utf-8", std::string(DashboardPage()), {}};
       }},
      {Method::kGet, "/dygraph.min.js", /*open=*/true,
       [](const HttpRequest&) { return ServeDygraphs("dygraph.min.js", "text/javascript"); }},
      {Method::kGet, "/dygraph.min.css", /*open=*/true,
       [](const HttpRequest&) { return ServeDygraphs("dygraph.min.css", "text/css"); }},
      {Method::kGet, "/history", /*open=*/false,
       [history](const HttpRequest& request) { return ServeHistory(history, request); }},
      {Method::kGet, "/status", /*open=*/false,
       [status](const HttpRequest&) -> HttpResponse {
         return {200, "application/json", StatusJson(status()), {}};
       }},
      {Method::kGet, "/metrics", /*open=*/false,
       [status](const HttpRequest&) -> HttpResponse {
         return {200, "text/plain; version=0.0.4", PrometheusText(status()), {}};
       }},
  };
}

}  // namespace

absl::StatusOr<std::unique_ptr<StatusHttpServer>> StatusHttpServer::Create(
    const std::string& address, std::function<hanabi_sad::LearnerStatus()> status,
    std::function<std::string(int64_t from)> history, HttpSecurity security) {
  HttpServerOptions options;
  options.name = "status HTTP server";
  options.address = address;
  options.routes = Routes(std::move(status), std::move(history));
  options.endpoints = kEndpoints;
  options.token_hint = "the dashboard: open /#token=TOKEN";
  options.workers = kWorkers;
  options.max_payload_bytes = kMaxPayloadBytes;
  const bool tls = !security.cert_file.empty();
  options.security = std::move(security);
  absl::StatusOr<std::unique_ptr<HttpServer>> server = HttpServer::Create(std::move(options));
  if (!server.ok()) return server.status();
  const HostPort parsed = *ParseHostPort(address);  // Create parsed it
  spdlog::info("status HTTP server listening on {}:{} ({}GET /, /status, /metrics, /history)",
               parsed.host, (*server)->port(), tls ? "HTTPS, " : "");
  return std::unique_ptr<StatusHttpServer>(new StatusHttpServer(*std::move(server)));
}

}  // namespace hanabi::learner
