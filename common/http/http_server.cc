#include "common/http/http_server.h"

#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <deque>
#include <map>
#include <optional>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "common/rpc/host_port.h"
#include "spdlog/spdlog.h"

namespace hanabi {
namespace {

// How often the loop looks at the connections' deadlines at least.
constexpr int kTickMs = 100;
// Bytes read from a socket at a time.
constexpr size_t kReadBytes = 16 * 1024;

const char* Reason(int status) {
  switch (status) {
    case 200: return "OK";
    case 400: return "Bad Request";
    case 401: return "Unauthorized";
    case 403: return "Forbidden";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    case 409: return "Conflict";
    case 411: return "Length Required";
    case 413: return "Payload Too Large";
    case 431: return "Request Header Fields Too Large";
    case 500: return "Internal Server Error";
    case 501: return "Not Implemented";
    case 503: return "Service Unavailable";
    default: return status < 300 ? "OK" : status < 500 ? "Client Error" : "Server Error";
  }
}

// "%41" -> "A", "+" -> " " (a query's form encoding); a bad escape is kept as it is.
std::string PercentDecode(absl::string_view in) {
  std::string out;
  out.reserve(in.size());
  for (size_t i = 0; i < in.size(); ++i) {
    if (in[i] == '+') {
      out += ' ';
    } else if (in[i] == '%' && i + 2 < in.size() && absl::ascii_isxdigit(in[i + 1]) &&
               absl::ascii_isxdigit(in[i + 2])) {
      int value = 0;
      (void)absl::SimpleHexAtoi(in.substr(i + 1, 2), &value);
      out += static_cast<char>(value);
      i += 2;
    } else {
      out += in[i];
    }
  }
  return out;
}

// A request's head, as parsed.
struct Head {
  std::string method;
  std::string path;
  std::map<std::string, std::string> params;
  std::map<std::string, std::string> headers;  // lower-case names
  bool http11 = true;
};

// Parses the head `text` (its lines, without the blank line that ends it). The error is the
// 400's body.
absl::StatusOr<Head> ParseHead(absl::string_view text) {
  std::vector<absl::string_view> lines = absl::StrSplit(text, "\r\n");
  if (lines.empty()) return absl::InvalidArgumentError("no request line");
  std::vector<absl::string_view> parts = absl::StrSplit(lines[0], ' ');
  if (parts.size() != 3 || parts[0].empty() || parts[1].empty() || parts[1][0] != '/' ||
      !absl::StartsWith(parts[2], "HTTP/1.")) {
    return absl::InvalidArgumentError("a malformed request line");
  }
  Head head;
  head.method = std::string(parts[0]);
  head.http11 = parts[2] != "HTTP/1.0";
  absl::string_view target = parts[1];
  if (size_t q = target.find('?'); q != absl::string_view::npos) {
    for (absl::string_view pair : absl::StrSplit(target.substr(q + 1), '&', absl::SkipEmpty())) {
      const size_t eq = pair.find('=');
      std::string name = PercentDecode(pair.substr(0, eq));
      std::string value = eq == absl::string_view::npos ? "" : PercentDecode(pair.substr(eq + 1));
      head.params.emplace(std::move(name), std::move(value));  // the first value of each name
    }
    target = target.substr(0, q);
  }
  head.path = PercentDecode(target);
  for (size_t i = 1; i < lines.size(); ++i) {
    const size_t colon = lines[i].find(':');
    if (colon == absl::string_view::npos || colon == 0 || lines[i][0] == ' ' ||
        lines[i][0] == '\t') {
      return absl::InvalidArgumentError("a malformed header line");
    }
    std::string name = absl::AsciiStrToLower(lines[i].substr(0, colon));
    std::string value(absl::StripAsciiWhitespace(lines[i].substr(colon + 1)));
    head.headers[name] = value;  // a repeated header: the last (none here is a list we read)
  }
  return head;
}

std::string HeaderOf(const Head& head, const std::string& name) {
  auto it = head.headers.find(name);
  return it == head.headers.end() ? "" : it->second;
}

}  // namespace

class HttpServer::Loop {
 public:
  explicit Loop(HttpServerOptions options) : options_(std::move(options)) {}
  ~Loop() { Stop(); }

  absl::Status Init(const HostPort& address);
  int port() const { return port_; }
  const std::string& name() const { return options_.name; }
  Stats stats() const {
    absl::MutexLock lock(&stats_mu_);
    return stats_;
  }

 private:
  // kDraining: the last answer is written and the sending side shut; what the client still
  // sends is read and dropped until it closes (or a short deadline), so that closing with its
  // bytes unread does not reset the connection and destroy the answer before it is read (a 413
  // to a client still sending its body, a 431 to one still sending garbage).
  enum class State { kHandshake, kReading, kHandling, kWriting, kDraining };
  struct Connection {
    uint64_t id = 0;
    int fd = -1;
    SSL* ssl = nullptr;
    State state = State::kReading;
    std::string in;         // read, not consumed
    std::string out;        // to write
    size_t out_at = 0;
    bool close_after = false;
    absl::Time since;       // of the wait for the current request (eviction's order)
    absl::Time deadline;    // of the current request, or of the answer's writing
    uint32_t events = 0;    // epoll's, as registered
    bool registered = false;
  };
  struct Job {
    uint64_t id;
    int fd;
    const HttpRoute* route;
    HttpRequest request;
    bool close_after;
  };
  struct Done {
    uint64_t id;
    int fd;
    HttpResponse response;
    bool close_after;
  };

  void Stop();
  void Run();
  void Accept();
  // Closes the oldest connection waiting for a request (idle or slow); false when none is.
  bool EvictOldestWaiting();
  void Close(int fd);
  void Watch(Connection& c, uint32_t events);
  void OnEvent(Connection& c, uint32_t events);
  // Drives the TLS handshake; false when the connection was closed.
  bool Handshake(Connection& c);
  // Reads what is there; false when the connection was closed (EOF, error).
  bool ReadAvailable(Connection& c);
  // Handles what `c.in` holds: a whole request goes to the workers (or is answered here).
  void Process(Connection& c);
  // The body of the request whose head ends at `body_at`: nullopt while it is not all there;
  // `bad` (the answer's status) when it cannot be taken.
  std::optional<std::string> TakeBody(Connection& c, const Head& head, size_t body_at, int* bad,
                                      size_t* consumed);
  void Answer(Connection& c, const HttpResponse& response, bool close_after);
  void Flush(Connection& c);
  // After the last answer of a connection: shut its sending side and drain (kDraining).
  void Linger(Connection& c);
  void Drain(Connection& c);
  void CheckDeadlines(absl::Time now);
  void TakeDone();
  void Work();
  void Count(int64_t Stats::*field, int64_t n = 1) {
    absl::MutexLock lock(&stats_mu_);
    stats_.*field += n;
  }
  const HttpRoute* Find(const std::string& method, const std::string& path, bool* path_known) const;
  std::optional<HttpResponse> Refusal(const HttpRoute& route, const Head& head) const;

  const HttpServerOptions options_;
  SSL_CTX* tls_ = nullptr;
  int listen_fd_ = -1;
  int epoll_fd_ = -1;
  int wake_fd_ = -1;  // eventfd: answers done, or stop
  int port_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread loop_;
  std::vector<std::thread> workers_;
  bool accepting_ = true;           // the loop's: off for a moment when out of descriptors
  absl::Time resume_accepting_;     // the loop's
  uint64_t next_id_ = 1;            // the loop's
  std::unordered_map<int, std::unique_ptr<Connection>> connections_;  // the loop's

  absl::Mutex jobs_mu_;
  std::deque<Job> jobs_ ABSL_GUARDED_BY(jobs_mu_);
  std::deque<Done> done_ ABSL_GUARDED_BY(jobs_mu_);
  bool jobs_closed_ ABSL_GUARDED_BY(jobs_mu_) = false;

  mutable absl::Mutex stats_mu_;
  Stats stats_ ABSL_GUARDED_BY(stats_mu_);
};

absl::Status HttpServer::Loop::Init(const HostPort& address) {
  const HttpSecurity& security = options_.security;
  if (!security.cert_file.empty()) {
    tls_ = SSL_CTX_new(TLS_server_method());
    if (tls_ == nullptr ||
        SSL_CTX_set_min_proto_version(tls_, TLS1_2_VERSION) != 1 ||
        SSL_CTX_use_certificate_chain_file(tls_, security.cert_file.c_str()) != 1 ||
        SSL_CTX_use_PrivateKey_file(tls_, security.key_file.c_str(), SSL_FILETYPE_PEM) != 1 ||
        SSL_CTX_check_private_key(tls_) != 1) {
      ERR_clear_error();
      return absl::InvalidArgumentError(
          absl::StrCat("the ", options_.name, " cannot load its TLS certificate and key"));
    }
    SSL_CTX_set_mode(tls_, SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string port = absl::StrCat(address.port);
  if (getaddrinfo(address.host.c_str(), port.c_str(), &hints, &found) != 0 || found == nullptr) {
    return absl::UnavailableError(absl::StrCat("cannot bind the ", options_.name, " to ",
                                               options_.address, " (no such host)"));
  }
  for (addrinfo* a = found; a != nullptr && listen_fd_ < 0; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (fd < 0) continue;
    // SO_REUSEADDR only allows a quick restart; SO_REUSEPORT (httplib's default before) let a
    // second server bind the same port and silently take half the requests.
    int yes = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
    if (::bind(fd, a->ai_addr, a->ai_addrlen) == 0 && ::listen(fd, 1024) == 0) {
      listen_fd_ = fd;
    } else {
      ::close(fd);
    }
  }
  freeaddrinfo(found);
  if (listen_fd_ < 0) {
    return absl::UnavailableError(absl::StrCat("cannot bind the ", options_.name, " to ",
                                               options_.address,
                                               " (in use, or not this machine's?)"));
  }
  sockaddr_storage bound{};
  socklen_t length = sizeof(bound);
  getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&bound), &length);
  port_ = ntohs(bound.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port
                                            : reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
  epoll_fd_ = epoll_create1(EPOLL_CLOEXEC);
  wake_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (epoll_fd_ < 0 || wake_fd_ < 0) {
    return absl::InternalError(absl::StrCat("the ", options_.name, ": ", strerror(errno)));
  }
  epoll_event listen_event{};
  listen_event.events = EPOLLIN;
  listen_event.data.fd = listen_fd_;
  epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, listen_fd_, &listen_event);
  epoll_event wake_event{};
  wake_event.events = EPOLLIN;
  wake_event.data.fd = wake_fd_;
  epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, wake_fd_, &wake_event);
  for (int i = 0; i < std::max(1, options_.workers); ++i) {
    workers_.emplace_back([this] { Work(); });
  }
  loop_ = std::thread([this] { Run(); });
  return absl::OkStatus();
}

void HttpServer::Loop::Stop() {
  if (!stopping_.exchange(true)) {
    if (wake_fd_ >= 0) {
      const uint64_t one = 1;
      (void)!::write(wake_fd_, &one, sizeof(one));
    }
  }
  if (loop_.joinable()) loop_.join();
  {
    absl::MutexLock lock(&jobs_mu_);
    jobs_closed_ = true;
  }
  for (std::thread& w : workers_) w.join();
  workers_.clear();
  for (auto& [fd, c] : connections_) {
    if (c->ssl != nullptr) SSL_free(c->ssl);
    ::close(fd);
  }
  connections_.clear();
  for (int* fd : {&listen_fd_, &epoll_fd_, &wake_fd_}) {
    if (*fd >= 0) ::close(*fd);
    *fd = -1;
  }
  if (tls_ != nullptr) SSL_CTX_free(tls_);
  tls_ = nullptr;
}

void HttpServer::Loop::Run() {
  std::vector<epoll_event> events(256);
  absl::Time next_check = absl::Now();
  while (!stopping_) {
    const int n = epoll_wait(epoll_fd_, events.data(), static_cast<int>(events.size()), kTickMs);
    for (int i = 0; i < n && !stopping_; ++i) {
      const int fd = events[i].data.fd;
      if (fd == listen_fd_) {
        Accept();
      } else if (fd == wake_fd_) {
        uint64_t count;
        (void)!::read(wake_fd_, &count, sizeof(count));
        TakeDone();
      } else if (auto it = connections_.find(fd); it != connections_.end()) {
        OnEvent(*it->second, events[i].events);
      }
    }
    const absl::Time now = absl::Now();
    if (!accepting_ && now >= resume_accepting_) {
      accepting_ = true;
      epoll_event e{};
      e.events = EPOLLIN;
      e.data.fd = listen_fd_;
      epoll_ctl(epoll_fd_, EPOLL_CTL_ADD, listen_fd_, &e);
    }
    if (now >= next_check) {
      CheckDeadlines(now);
      next_check = now + absl::Milliseconds(kTickMs);
    }
  }
}

void HttpServer::Loop::Accept() {
  while (true) {
    const int fd = accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      if (errno == EINTR) continue;
      if ((errno == EMFILE || errno == ENFILE) && EvictOldestWaiting()) continue;
      if (errno == EMFILE || errno == ENFILE) {
        // Out of descriptors with nothing to evict: the backlog waits a moment (the listening
        // socket stays readable, which would spin the loop).
        epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, listen_fd_, nullptr);
        accepting_ = false;
        resume_accepting_ = absl::Now() + absl::Milliseconds(kTickMs);
      }
      return;  // EAGAIN: none left
    }
    if (static_cast<int>(connections_.size()) >= options_.max_connections &&
        !EvictOldestWaiting()) {
      ::close(fd);  // every connection is in the middle of a request: this one waits for none
      continue;
    }
    int yes = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof(yes));
    auto c = std::make_unique<Connection>();
    c->id = next_id_++;
    c->fd = fd;
    c->since = absl::Now();
    c->deadline = c->since + options_.request_timeout;
    if (tls_ != nullptr) {
      c->ssl = SSL_new(tls_);
      SSL_set_fd(c->ssl, fd);
      SSL_set_accept_state(c->ssl);
      c->state = State::kHandshake;
    }
    Connection& added = *c;
    connections_[fd] = std::move(c);
    Watch(added, EPOLLIN);
    Count(&Stats::accepted);
    {
      absl::MutexLock lock(&stats_mu_);
      stats_.open = static_cast<int64_t>(connections_.size());
    }
  }
}

bool HttpServer::Loop::EvictOldestWaiting() {
  Connection* oldest = nullptr;
  for (auto& [fd, c] : connections_) {
    if ((c->state == State::kHandshake || c->state == State::kReading ||
         c->state == State::kDraining) &&
        (oldest == nullptr || c->since < oldest->since)) {
      oldest = c.get();
    }
  }
  if (oldest == nullptr) return false;
  Count(&Stats::evicted);
  Close(oldest->fd);
  return true;
}

void HttpServer::Loop::Close(int fd) {
  auto it = connections_.find(fd);
  if (it == connections_.end()) return;
  epoll_ctl(epoll_fd_, EPOLL_CTL_DEL, fd, nullptr);
  if (it->second->ssl != nullptr) {
    // A close_notify if it goes out (a draining one sent its own); no wait for one back.
    if (it->second->state != State::kDraining) (void)SSL_shutdown(it->second->ssl);
    SSL_free(it->second->ssl);
    ERR_clear_error();
  }
  ::close(fd);
  connections_.erase(it);
  absl::MutexLock lock(&stats_mu_);
  stats_.open = static_cast<int64_t>(connections_.size());
}

void HttpServer::Loop::Watch(Connection& c, uint32_t events) {
  // Level-triggered, and never EPOLLRDHUP: a client that half-closed after its request would
  // wake the loop without end while the request is handled. EOF is seen when a read returns 0;
  // EPOLLHUP and EPOLLERR are reported whatever the mask.
  if (c.registered && c.events == events) return;
  epoll_event e{};
  e.events = events;
  e.data.fd = c.fd;
  epoll_ctl(epoll_fd_, c.registered ? EPOLL_CTL_MOD : EPOLL_CTL_ADD, c.fd, &e);
  c.events = events;
  c.registered = true;
}

void HttpServer::Loop::OnEvent(Connection& c, uint32_t events) {
  const int fd = c.fd;
  if (c.state == State::kHandshake) {
    if (!Handshake(c)) return;
    if (c.state == State::kHandshake) return;
  }
  if (c.state == State::kWriting) {
    Flush(c);
    return;
  }
  if (c.state == State::kDraining) {
    Drain(c);
    return;
  }
  if (c.state == State::kHandling) {
    // Nothing is read while a request is handled; a hang-up is seen when the answer is written.
    if ((events & (EPOLLHUP | EPOLLERR)) != 0) Close(fd);
    return;
  }
  if (!ReadAvailable(c)) return;
  Process(c);
}

bool HttpServer::Loop::Handshake(Connection& c) {
  const int fd = c.fd;
  const int result = SSL_do_handshake(c.ssl);
  if (result == 1) {
    c.state = State::kReading;
    Watch(c, EPOLLIN);
    // Application data may already be in OpenSSL's buffer, behind the handshake's last record.
    if (!ReadAvailable(c)) return false;
    Process(c);  // may close it
    return connections_.count(fd) > 0;
  }
  switch (SSL_get_error(c.ssl, result)) {
    case SSL_ERROR_WANT_READ:
      Watch(c, EPOLLIN);
      return true;
    case SSL_ERROR_WANT_WRITE:
      Watch(c, EPOLLOUT);
      return true;
    default:
      ERR_clear_error();
      Close(c.fd);  // not TLS, or refused: nothing to answer
      return false;
  }
}

bool HttpServer::Loop::ReadAvailable(Connection& c) {
  char buffer[kReadBytes];
  // At most one head and body more than the bound, so that a flood is refused, not buffered.
  const size_t bound = options_.max_head_bytes + options_.max_payload_bytes + kReadBytes;
  while (c.in.size() < bound) {
    ssize_t n;
    if (c.ssl != nullptr) {
      n = SSL_read(c.ssl, buffer, sizeof(buffer));
      if (n <= 0) {
        const int error = SSL_get_error(c.ssl, static_cast<int>(n));
        if (error == SSL_ERROR_WANT_READ) return true;
        if (error == SSL_ERROR_WANT_WRITE) {
          Watch(c, EPOLLIN | EPOLLOUT);
          return true;
        }
        ERR_clear_error();
        Close(c.fd);
        return false;
      }
    } else {
      n = ::recv(c.fd, buffer, sizeof(buffer), 0);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return true;
      if (n <= 0) {
        Close(c.fd);
        return false;
      }
    }
    c.in.append(buffer, static_cast<size_t>(n));
  }
  return true;
}

const HttpRoute* HttpServer::Loop::Find(const std::string& method, const std::string& path,
                                        bool* path_known) const {
  *path_known = false;
  for (const HttpRoute& route : options_.routes) {
    if (route.path != path) continue;
    *path_known = true;
    const bool get = route.method == HttpRoute::Method::kGet;
    if ((get && method == "GET") || (!get && method == "POST")) return &route;
  }
  return nullptr;
}

std::optional<HttpResponse> HttpServer::Loop::Refusal(const HttpRoute& route,
                                                      const Head& head) const {
  if (!options_.security.authorize || route.open) return std::nullopt;
  const absl::Status allowed = options_.security.authorize(HeaderOf(head, "authorization"));
  if (allowed.ok()) return std::nullopt;
  if (absl::IsPermissionDenied(allowed)) {
    return HttpResponse::Text(403, absl::StrCat(allowed.message(), "\n"));
  }
  HttpResponse refusal = HttpResponse::Text(
      401, absl::StrCat(allowed.message(), ": a token is needed: send 'Authorization: Bearer TOKEN'",
                        options_.token_hint.empty() ? "" : " (", options_.token_hint,
                        options_.token_hint.empty() ? "" : ")", "\n"));
  refusal.headers.emplace_back("WWW-Authenticate", "Bearer");
  return refusal;
}

std::optional<std::string> HttpServer::Loop::TakeBody(Connection& c, const Head& head,
                                                      size_t body_at, int* bad,
                                                      size_t* consumed) {
  const std::string transfer = absl::AsciiStrToLower(HeaderOf(head, "transfer-encoding"));
  const std::string length_text = HeaderOf(head, "content-length");
  const size_t limit = options_.max_payload_bytes;
  if (!transfer.empty()) {
    if (transfer != "chunked" || !length_text.empty()) {
      *bad = transfer != "chunked" ? 501 : 400;
      return std::nullopt;
    }
    // Chunked: each chunk's size, its data, until a chunk of size 0 and the blank line after
    // the trailers; the whole counted against the limit as it arrives.
    std::string body;
    size_t at = body_at;
    while (true) {
      const size_t line_end = c.in.find("\r\n", at);
      if (line_end == std::string::npos) {
        if (c.in.size() - at > 64) *bad = 400;  // no chunk-size line is that long
        return std::nullopt;
      }
      absl::string_view size_text = absl::string_view(c.in).substr(at, line_end - at);
      size_text = size_text.substr(0, size_text.find(';'));  // extensions
      uint64_t size = 0;
      if (size_text.empty() || size_text.size() > 16 ||
          !absl::SimpleHexAtoi(absl::StripAsciiWhitespace(size_text), &size)) {
        *bad = 400;
        return std::nullopt;
      }
      if (body.size() + size > limit) {
        *bad = 413;
        return std::nullopt;
      }
      at = line_end + 2;
      if (size == 0) {
        // Trailers (ignored) until a blank line.
        const size_t end = c.in.find("\r\n", at);
        if (end == std::string::npos) return std::nullopt;
        if (end != at) {
          const size_t blank = c.in.find("\r\n\r\n", at);
          if (blank == std::string::npos) return std::nullopt;
          at = blank + 4;
        } else {
          at = end + 2;
        }
        *consumed = at;
        return body;
      }
      if (c.in.size() < at + size + 2) return std::nullopt;
      if (c.in.compare(at + size, 2, "\r\n") != 0) {
        *bad = 400;
        return std::nullopt;
      }
      body.append(c.in, at, size);
      at += size + 2;
    }
  }
  if (length_text.empty()) {
    // No length, not chunked: a request has no body (HTTP/1.1); what follows is the next
    // request, and garbage there is a 400.
    *consumed = body_at;
    return std::string();
  }
  uint64_t length = 0;
  if (!absl::SimpleAtoi(length_text, &length)) {
    *bad = 400;
    return std::nullopt;
  }
  if (length > limit) {
    *bad = 413;
    return std::nullopt;
  }
  if (c.in.size() < body_at + length) return std::nullopt;
  *consumed = body_at + length;
  return c.in.substr(body_at, length);
}

void HttpServer::Loop::Process(Connection& c) {
  if (c.state != State::kReading) return;
  const size_t head_end = c.in.find("\r\n\r\n");
  if (head_end == std::string::npos) {
    if (c.in.size() > options_.max_head_bytes) {
      Answer(c, HttpResponse::Text(431, "the request's head is too large\n"), true);
    }
    return;  // more to come, within the request's deadline
  }
  if (head_end > options_.max_head_bytes) {
    Answer(c, HttpResponse::Text(431, "the request's head is too large\n"), true);
    return;
  }
  auto head = ParseHead(absl::string_view(c.in).substr(0, head_end));
  if (!head.ok()) {
    Answer(c, HttpResponse::Text(400, absl::StrCat(head.status().message(), "\n")), true);
    return;
  }
  if (head->method != "GET" && head->method != "POST") {
    HttpResponse refused = HttpResponse::Text(405, "only GET and POST are served\n");
    refused.headers.emplace_back("Allow", "GET, POST");
    Answer(c, refused, true);
    return;
  }
  // The body's size is known from the head: refused before anything of it is read.
  if (uint64_t length = 0;
      absl::SimpleAtoi(HeaderOf(*head, "content-length"), &length) &&
      length > options_.max_payload_bytes) {
    Answer(c, HttpResponse::Text(413, "the request's body is too large\n"), true);
    return;
  }
  bool path_known = false;
  const HttpRoute* route = Find(head->method, head->path, &path_known);
  if (route == nullptr) {
    Answer(c, HttpResponse::Text(404, absl::StrCat("not found; ", options_.endpoints, "\n")),
           true);
    return;
  }
  // The token from the head, before the body is read: no data, no worker for a caller refused.
  if (std::optional<HttpResponse> refusal = Refusal(*route, *head)) {
    Answer(c, *refusal, true);
    return;
  }
  int bad = 0;
  size_t consumed = 0;
  std::optional<std::string> body = TakeBody(c, *head, head_end + 4, &bad, &consumed);
  if (bad != 0) {
    Answer(c,
           HttpResponse::Text(bad, bad == 413 ? "the request's body is too large\n"
                                              : "the request's body is malformed\n"),
           true);
    return;
  }
  if (!body) return;  // more to come
  const std::string connection = absl::AsciiStrToLower(HeaderOf(*head, "connection"));
  const bool close_after =
      connection == "close" || (!head->http11 && connection != "keep-alive");
  Job job{c.id, c.fd, route, {head->path, std::move(head->params), *std::move(body)}, close_after};
  c.in.erase(0, consumed);
  {
    absl::MutexLock lock(&jobs_mu_);
    if (static_cast<int>(jobs_.size()) < options_.queue_depth) {
      jobs_.push_back(std::move(job));
      c.state = State::kHandling;
      Watch(c, 0);  // nothing read while it is handled
      return;
    }
  }
  Count(&Stats::busy);
  HttpResponse busy = HttpResponse::Text(503, "the server is busy; try again in a second\n");
  busy.headers.emplace_back("Retry-After", "1");
  Answer(c, busy, true);
}

void HttpServer::Loop::Answer(Connection& c, const HttpResponse& response, bool close_after) {
  std::string out = absl::StrCat("HTTP/1.1 ", response.status, " ", Reason(response.status),
                                 "\r\nContent-Type: ", response.content_type,
                                 "\r\nContent-Length: ", response.body.size(), "\r\nConnection: ",
                                 close_after ? "close" : "keep-alive", "\r\n");
  for (const auto& [name, value] : response.headers) absl::StrAppend(&out, name, ": ", value, "\r\n");
  absl::StrAppend(&out, "\r\n", response.body);
  c.out = std::move(out);
  c.out_at = 0;
  c.close_after = close_after;
  c.state = State::kWriting;
  c.deadline = absl::Now() + options_.write_timeout;
  Flush(c);
}

void HttpServer::Loop::Flush(Connection& c) {
  while (c.out_at < c.out.size()) {
    ssize_t n;
    if (c.ssl != nullptr) {
      n = SSL_write(c.ssl, c.out.data() + c.out_at, static_cast<int>(c.out.size() - c.out_at));
      if (n <= 0) {
        const int error = SSL_get_error(c.ssl, static_cast<int>(n));
        if (error == SSL_ERROR_WANT_WRITE || error == SSL_ERROR_WANT_READ) {
          Watch(c, error == SSL_ERROR_WANT_WRITE ? EPOLLOUT : EPOLLIN);
          return;
        }
        ERR_clear_error();
        Close(c.fd);
        return;
      }
    } else {
      n = ::send(c.fd, c.out.data() + c.out_at, c.out.size() - c.out_at, MSG_NOSIGNAL);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
        Watch(c, EPOLLOUT);
        return;
      }
      if (n <= 0) {
        Close(c.fd);
        return;
      }
    }
    c.out_at += static_cast<size_t>(n);
  }
  if (c.close_after) {
    Linger(c);
    return;
  }
  // Kept alive: the next request, with a deadline of its own.
  c.out.clear();
  c.out_at = 0;
  c.state = State::kReading;
  c.since = absl::Now();
  c.deadline = c.since + options_.request_timeout;
  Watch(c, EPOLLIN);
  if (!c.in.empty()) Process(c);  // a pipelined request already read
}

void HttpServer::Loop::Linger(Connection& c) {
  if (c.ssl != nullptr) {
    (void)SSL_shutdown(c.ssl);  // close_notify; what follows on the socket is dropped raw
    ERR_clear_error();
  }
  if (::shutdown(c.fd, SHUT_WR) != 0) {
    Close(c.fd);
    return;
  }
  c.state = State::kDraining;
  c.in.clear();
  // Long enough for the client to read the answer and close; a client that goes on sending is
  // cut at the deadline (and the drain never costs more than the loop's reads).
  c.deadline = absl::Now() + std::min(options_.request_timeout, absl::Seconds(2));
  Watch(c, EPOLLIN);
  Drain(c);
}

void HttpServer::Loop::Drain(Connection& c) {
  char buffer[16384];
  while (true) {
    const ssize_t n = ::recv(c.fd, buffer, sizeof(buffer), 0);
    if (n > 0) continue;
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return;
    Close(c.fd);  // the client closed (0) or the connection failed
    return;
  }
}

void HttpServer::Loop::CheckDeadlines(absl::Time now) {
  std::vector<int> late;
  int64_t timed_out = 0;
  for (const auto& [fd, c] : connections_) {
    if (c->state != State::kHandling && now >= c->deadline) {
      late.push_back(fd);
      timed_out += c->state != State::kDraining;  // a drain's end is no client's fault
    }
  }
  // A request not whole in time (whatever its pace), or an answer its client does not read.
  for (int fd : late) Close(fd);
  if (timed_out > 0) Count(&Stats::timed_out, timed_out);
}

void HttpServer::Loop::TakeDone() {
  std::deque<Done> done;
  {
    absl::MutexLock lock(&jobs_mu_);
    done.swap(done_);
  }
  for (Done& d : done) {
    auto it = connections_.find(d.fd);
    // Gone (hung up, timed out) or the descriptor reused by a newer connection.
    if (it == connections_.end() || it->second->id != d.id) continue;
    Answer(*it->second, d.response, d.close_after);
  }
}

void HttpServer::Loop::Work() {
  while (true) {
    Job job{};
    {
      absl::MutexLock lock(&jobs_mu_);
      auto ready = [this]() ABSL_SHARED_LOCKS_REQUIRED(jobs_mu_) {
        return jobs_closed_ || !jobs_.empty();
      };
      jobs_mu_.Await(absl::Condition(&ready));
      if (jobs_closed_) return;
      job = std::move(jobs_.front());
      jobs_.pop_front();
    }
    HttpResponse response;
    try {
      response = job.route->handler(job.request);
    } catch (const std::exception& e) {
      spdlog::error("{}: a handler of {} threw: {}", options_.name, job.route->path, e.what());
      response = HttpResponse::Text(500, "the handler failed\n");
    }
    {
      absl::MutexLock lock(&jobs_mu_);
      done_.push_back({job.id, job.fd, std::move(response), job.close_after});
    }
    const uint64_t one = 1;
    (void)!::write(wake_fd_, &one, sizeof(one));
  }
}

HttpServer::HttpServer(std::unique_ptr<Loop> loop) : loop_(std::move(loop)) {}

HttpServer::~HttpServer() {
  const int port = loop_->port();
  const std::string name = loop_->name();
  loop_.reset();
  spdlog::info("{} on port {} stopped", name, port);
}

int HttpServer::port() const { return loop_->port(); }

HttpServer::Stats HttpServer::stats() const { return loop_->stats(); }

absl::StatusOr<std::unique_ptr<HttpServer>> HttpServer::Create(HttpServerOptions options) {
  absl::StatusOr<HostPort> parsed = ParseHostPort(options.address);
  if (!parsed.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(options.name, " address ", parsed.status().message()));
  }
  auto loop = std::make_unique<Loop>(std::move(options));
  if (absl::Status s = loop->Init(*parsed); !s.ok()) return s;
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(loop)));
}

}  // namespace hanabi
