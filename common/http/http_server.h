// A small HTTP(S) server for the project's pages and their data (the learner's dashboard and
// status, the play page): routes of exact paths to handlers, HTTPS with a certificate and key,
// a bearer-token check for every route not marked open, bounded request bodies, and a worker
// pool whose size bounds how many slow clients can hold it. cpp-httplib does the protocol; this
// header keeps its defines and OpenSSL's headers out of the code that serves.
//
// The listening thread and the workers are owned by the object; the destructor stops and joins
// them. Handlers run on worker threads, several at once: they must be thread-safe, and what
// they refer to must outlive the server.
#ifndef HANABI_SAD_COMMON_HTTP_HTTP_SERVER_H_
#define HANABI_SAD_COMMON_HTTP_HTTP_SERVER_H_

#include <cstddef>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace hanabi {

struct HttpSecurity {
  // Both set: HTTPS with these PEM files.
  std::string cert_file;
  std::string key_file;
  // Set: whether an Authorization header's value may use the routes that are not open
  // (thread-safe): OK, UNAUTHENTICATED (401) or PERMISSION_DENIED (403), with a message for the
  // body.
  std::function<absl::Status(const std::string& authorization)> authorize;
};

struct HttpRequest {
  std::string path;
  std::map<std::string, std::string> params;  // the query's, the first value of each name
  std::string body;
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "text/plain";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;

  static HttpResponse Text(int status, std::string body) {
    return {status, "text/plain", std::move(body), {}};
  }
};

struct HttpRoute {
  enum class Method { kGet, kPost };
  Method method = Method::kGet;
  std::string path;
  // Served without a token: pages and libraries that hold no data.
  bool open = false;
  std::function<HttpResponse(const HttpRequest&)> handler;
};

struct HttpServerOptions {
  // For logs and errors: "status HTTP server", "play server".
  std::string name = "HTTP server";
  // "host:port" ("[::1]:port" for IPv6; port 0 picks a free one).
  std::string address;
  std::vector<HttpRoute> routes;
  HttpSecurity security;
  // The body of a 404, after "not found; ": what the server does serve.
  std::string endpoints;
  // Appended to a 401's body: how a person gives the token ("the dashboard: open
  // /#token=TOKEN").
  std::string token_hint;
  // Workers serving connections at once: a slow client holds one for as long as it trickles
  // bytes within the read timeout, so a few of them must not take every worker.
  int workers = 8;
  // Bytes of request body accepted (413 beyond).
  size_t max_payload_bytes = 64 * 1024;
};

class HttpServer {
 public:
  // Binds options.address and starts serving.
  // Errors: INVALID_ARGUMENT when the address is not host:port with a port in 0..65535, or
  // when the certificate or key cannot be loaded; UNAVAILABLE, naming the address, when it
  // cannot be bound (in use, no such host).
  static absl::StatusOr<std::unique_ptr<HttpServer>> Create(HttpServerOptions options);

  // Stops accepting, waits for the requests in flight (at most about a second for an idle
  // keep-alive connection) and joins the threads.
  ~HttpServer();

  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // The bound port (the one picked when the address said 0).
  int port() const;

 private:
  class Serving;  // cpp-httplib's server and the listening thread
  explicit HttpServer(std::unique_ptr<Serving> serving);

  std::unique_ptr<Serving> serving_;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HTTP_HTTP_SERVER_H_
