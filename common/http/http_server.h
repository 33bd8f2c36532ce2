// A small HTTP(S) server for the project's pages and their data (the learner's dashboard and
// status, the play page): routes of exact paths to handlers, HTTPS with a certificate and key,
// a bearer-token check for every route not marked open, bounded request heads and bodies.
//
// Built to cost nothing for a crowd on a port others can reach (learner.http_address): one
// event loop (epoll, non-blocking sockets, OpenSSL's non-blocking handshake) holds every
// connection, so an idle or slow client costs a file descriptor and never a worker. Bounds:
//   - at most `max_connections` open; a new one beyond evicts the oldest connection still
//     waiting for its request (an idle or slow one), so a crowd of idle connections cannot keep
//     a real client out, and the process never runs out of descriptors because of them;
//   - the whole request (TLS handshake, head and body) within `request_timeout` of the
//     connection or of its previous answer, whatever its pace (a slow client that sends a byte
//     every 300 ms is cut at the deadline, not kept alive by each byte);
//   - a head of at most `max_head_bytes` (431 beyond) and a body of at most
//     `max_payload_bytes` (413 beyond, also for a chunked body, counted as it arrives), refused
//     before it is read; a body without a length (neither Content-Length nor chunked) is none,
//     and what follows it must be the next request;
//   - the token checked from the head, before any body is read (401 / 403);
//   - handlers run on `workers` threads fed by a queue of at most `queue_depth` requests: a
//     request beyond is answered 503 (Retry-After: 1) at once.
// Why not a library: cpp-httplib (used before) gives each connection a worker for as long as it
// trickles bytes within a per-read timeout, and libmicrohttpd bounds a connection by
// inactivity only and refuses new connections at its limit rather than evicting idle ones; a
// crowd of idle or slow clients then keeps real ones out either way.
//
// The event loop's thread and the workers are owned by the object; the destructor stops and
// joins them. Handlers run on worker threads, several at once: they must be thread-safe, and
// what they refer to must outlive the server.
#ifndef HANABI_SAD_COMMON_HTTP_HTTP_SERVER_H_
#define HANABI_SAD_COMMON_HTTP_HTTP_SERVER_H_

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"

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
  // Threads running handlers.
  int workers = 8;
  // Requests waiting for a worker at most (503 beyond).
  int queue_depth = 64;
  // Bytes of request body accepted (413 beyond), and of a request's head (431 beyond).
  size_t max_payload_bytes = 64 * 1024;
  size_t max_head_bytes = 16 * 1024;
  // Connections open at most; a new one beyond evicts the oldest still waiting for a request.
  int max_connections = 256;
  // The whole request, TLS handshake included, from the connection (or from the previous
  // answer on a kept-alive connection) to its last byte; and the answer's writing.
  absl::Duration request_timeout = absl::Seconds(5);
  absl::Duration write_timeout = absl::Seconds(10);
};

class HttpServer {
 public:
  // Binds options.address and starts serving.
  // Errors: INVALID_ARGUMENT when the address is not host:port with a port in 0..65535, or
  // when the certificate or key cannot be loaded; UNAVAILABLE, naming the address, when it
  // cannot be bound (in use, no such host).
  static absl::StatusOr<std::unique_ptr<HttpServer>> Create(HttpServerOptions options);

  // Stops accepting, closes every connection (a request being handled is finished first, its
  // answer dropped) and joins the threads.
  ~HttpServer();

  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  // The bound port (the one picked when the address said 0).
  int port() const;

  // What the server has done since it started, for tests and logs.
  struct Stats {
    int64_t accepted = 0;
    int64_t evicted = 0;       // idle or slow connections closed for a newer one
    int64_t timed_out = 0;     // requests cut at request_timeout (or answers at write_timeout)
    int64_t busy = 0;          // answered 503: the queue was full
    int64_t open = 0;          // connections open now
  };
  Stats stats() const;

 private:
  class Loop;  // the event loop, its connections and the workers
  explicit HttpServer(std::unique_ptr<Loop> loop);

  std::unique_ptr<Loop> loop_;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HTTP_HTTP_SERVER_H_
