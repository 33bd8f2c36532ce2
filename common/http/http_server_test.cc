// The pages' HTTP server on 127.0.0.1 against the clients a port others can reach meets: slow
// ones, idle ones by the hundred, bodies over the limit however they are framed, a flood with
// a refused token, more requests than its workers take. Raw sockets, so that each sends exactly
// what it means to.
#include "common/http/http_server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "common/base/open_files.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/http_clients.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

using test_support::ConnectLoopback;
using SlowClient = test_support::SlowHttpClient;

// Sends `request` on a new connection and reads the answer until the server closes it or (unless
// `until_close`) a whole answer, by its Content-Length, is there. Empty when nothing came.
std::string Exchange(int port, const std::string& request, bool until_close = false) {
  const int fd = ConnectLoopback(port);
  if (fd < 0) return "";
  (void)::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
  std::string answer;
  char buffer[4096];
  while (true) {
    const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
    if (n <= 0) break;
    answer.append(buffer, static_cast<size_t>(n));
    const size_t head_end = answer.find("\r\n\r\n");
    const size_t length_at = answer.find("Content-Length: ");
    if (!until_close && head_end != std::string::npos && length_at != std::string::npos) {
      const size_t length = std::stoul(answer.substr(length_at + 16));
      if (answer.size() >= head_end + 4 + length) break;
    }
  }
  ::close(fd);
  return answer;
}

std::string Get(int port, const std::string& path, const std::string& authorization = "") {
  return Exchange(port, absl::StrCat("GET ", path, " HTTP/1.1\r\nHost: t\r\n",
                                     authorization.empty() ? "" : "Authorization: ",
                                     authorization, authorization.empty() ? "" : "\r\n",
                                     "Connection: close\r\n\r\n"));
}

class HttpServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    RaiseOpenFileLimit();
    options_.name = "test server";
    options_.address = "127.0.0.1:0";
    options_.endpoints = "GET /ok, POST /echo";
    options_.max_payload_bytes = 1024;
    options_.routes = {
        {HttpRoute::Method::kGet, "/ok", false,
         [this](const HttpRequest&) {
           ++handled_;
           return HttpResponse::Text(200, "ok\n");
         }},
        {HttpRoute::Method::kPost, "/echo", false,
         [this](const HttpRequest& request) {
           ++handled_;
           return HttpResponse::Text(200, absl::StrCat("[", request.body, "]"));
         }},
    };
  }
  void Start() {
    auto server = HttpServer::Create(options_);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
  }
  int port() const { return server_->port(); }

  HttpServerOptions options_;
  std::atomic<int> handled_{0};
  std::unique_ptr<HttpServer> server_;
};

TEST_F(HttpServerTest, ServesRoutesKeepsConnectionsAliveAndDecodesTheQuery) {
  options_.routes.push_back({HttpRoute::Method::kGet, "/query", false, [](const HttpRequest& r) {
                               return HttpResponse::Text(
                                   200, absl::StrCat(r.params.at("a"), "|", r.params.at("b")));
                             }});
  Start();
  EXPECT_THAT(Get(port(), "/ok"), StartsWith("HTTP/1.1 200 OK"));
  EXPECT_THAT(Get(port(), "/query?a=x%20y&b=1+2&a=second"), HasSubstr("\r\n\r\nx y|1 2"));
  // Two requests on one connection, the second sent before the first is answered.
  const std::string two = Exchange(
      port(),
      "GET /ok HTTP/1.1\r\nHost: t\r\n\r\nGET /ok HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n",
      /*until_close=*/true);
  EXPECT_THAT(two, StartsWith("HTTP/1.1 200 OK"));
  EXPECT_THAT(two.substr(two.find("ok\n") + 3), StartsWith("HTTP/1.1 200 OK")) << two;
  EXPECT_EQ(handled_, 3);
  EXPECT_THAT(Get(port(), "/nothing"), HasSubstr("not found; GET /ok, POST /echo"));
}

TEST_F(HttpServerTest, BodiesOverTheLimitAreRefusedHoweverTheyAreFramed) {
  Start();
  // A length over the limit: refused from the head, before the body is sent.
  EXPECT_THAT(Exchange(port(), "POST /echo HTTP/1.1\r\nHost: t\r\nContent-Length: 100000\r\n\r\n"),
              StartsWith("HTTP/1.1 413"));
  // Chunked: counted as the chunks arrive, refused once past the limit.
  std::string chunked = "POST /echo HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n\r\n";
  for (int i = 0; i < 20; ++i) absl::StrAppend(&chunked, "64\r\n", std::string(100, 'x'), "\r\n");
  absl::StrAppend(&chunked, "0\r\n\r\n");
  EXPECT_THAT(Exchange(port(), chunked), StartsWith("HTTP/1.1 413"));
  // Chunked within the limit is decoded.
  EXPECT_THAT(Exchange(port(),
                       "POST /echo HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n"
                       "Connection: close\r\n\r\n3\r\nabc\r\n2;ext=1\r\nde\r\n0\r\n\r\n"),
              HasSubstr("[abcde]"));
  // No length at all: the request has no body, and a megabyte after it is no request.
  // (Read until the server closes: both answers, however the reads split them.)
  const std::string lengthless = Exchange(
      port(), absl::StrCat("POST /echo HTTP/1.1\r\nHost: t\r\n\r\n", std::string(1 << 20, 'y')),
      /*until_close=*/true);
  EXPECT_THAT(lengthless, HasSubstr("[]"));
  EXPECT_THAT(lengthless, HasSubstr("HTTP/1.1 431")) << "the garbage after it, as a head";
  // A head past its bound.
  EXPECT_THAT(Exchange(port(), absl::StrCat("GET /ok HTTP/1.1\r\nX: ", std::string(40000, 'h'),
                                            "\r\n\r\n")),
              StartsWith("HTTP/1.1 431"));
  EXPECT_EQ(handled_, 2) << "the chunked echo and the length-less one, nothing else";
}

TEST_F(HttpServerTest, SixteenSlowClientsAndHundredsOfIdleOnesDoNotStarveIt) {
  // Before, 8 slow clients held all 8 workers (each byte within the read timeout kept them),
  // and a thousand idle connections took the process's descriptors.
  options_.max_connections = 128;
  options_.request_timeout = absl::Seconds(3);
  Start();
  std::vector<std::unique_ptr<SlowClient>> slow;
  for (int i = 0; i < 16; ++i) slow.push_back(std::make_unique<SlowClient>(port(), "/ok"));
  std::vector<int> idle;
  for (int i = 0; i < 400; ++i) idle.push_back(ConnectLoopback(port()));
  absl::SleepFor(absl::Milliseconds(500));  // all of them taken by now
  for (int i = 0; i < 10; ++i) {
    const absl::Time start = absl::Now();
    EXPECT_THAT(Get(port(), "/ok"), StartsWith("HTTP/1.1 200")) << i;
    EXPECT_LT(absl::Now() - start, absl::Seconds(2)) << i;
  }
  const HttpServer::Stats stats = server_->stats();
  EXPECT_GT(stats.evicted, 0) << "the idle ones made room";
  EXPECT_LE(stats.open, options_.max_connections);
  // The slow clients are cut at the request's deadline, however steadily they trickle.
  slow.resize(0);
  for (int fd : idle) {
    if (fd >= 0) ::close(fd);
  }
}

TEST_F(HttpServerTest, ASlowRequestIsCutAtItsDeadlineWhateverItsPace) {
  options_.request_timeout = absl::Seconds(1);
  Start();
  SlowClient slow(port(), "/ok");
  const absl::Time start = absl::Now();
  while (server_->stats().timed_out == 0 && absl::Now() - start < absl::Seconds(10)) {
    absl::SleepFor(absl::Milliseconds(50));
  }
  EXPECT_EQ(server_->stats().timed_out, 1);
  EXPECT_LT(absl::Now() - start, absl::Seconds(3));
}

TEST_F(HttpServerTest, AFloodWithARefusedTokenCostsNoWorkerAndRealCallersGoOn) {
  options_.security.authorize = [](const std::string& authorization) {
    if (authorization == "Bearer viewer") return absl::OkStatus();
    if (authorization == "Bearer actor") return absl::PermissionDeniedError("an actor's token");
    return absl::UnauthenticatedError("no token");
  };
  options_.workers = 1;
  Start();
  std::atomic<bool> stop{false};
  std::atomic<int> refused{0};
  std::vector<std::thread> flood;
  for (int t = 0; t < 4; ++t) {
    flood.emplace_back([&] {
      while (!stop) {
        if (absl::StartsWith(Get(port(), "/ok", "Bearer actor"), "HTTP/1.1 403")) ++refused;
      }
    });
  }
  absl::SleepFor(absl::Milliseconds(300));
  for (int i = 0; i < 10; ++i) {
    const absl::Time start = absl::Now();
    EXPECT_THAT(Get(port(), "/ok", "Bearer viewer"), StartsWith("HTTP/1.1 200")) << i;
    EXPECT_LT(absl::Now() - start, absl::Seconds(2)) << i;
  }
  stop = true;
  for (std::thread& t : flood) t.join();
  EXPECT_GT(refused, 50);
  EXPECT_EQ(handled_, 10) << "no refused request reached a handler";
  EXPECT_THAT(Get(port(), "/ok"), StartsWith("HTTP/1.1 401"));
}

TEST_F(HttpServerTest, RequestsBeyondTheQueueAreAnswered503AtOnce) {
  absl::Notification release;
  options_.workers = 1;
  options_.queue_depth = 1;
  options_.routes.push_back({HttpRoute::Method::kGet, "/block", false, [&](const HttpRequest&) {
                               release.WaitForNotificationWithTimeout(absl::Seconds(20));
                               return HttpResponse::Text(200, "done\n");
                             }});
  Start();
  std::thread first([&] { (void)Get(port(), "/block"); });   // the worker
  absl::SleepFor(absl::Milliseconds(200));
  std::thread second([&] { (void)Get(port(), "/block"); });  // the queue
  absl::SleepFor(absl::Milliseconds(200));
  const std::string third = Get(port(), "/ok");
  EXPECT_THAT(third, StartsWith("HTTP/1.1 503"));
  EXPECT_THAT(third, HasSubstr("Retry-After: 1"));
  EXPECT_EQ(server_->stats().busy, 1);
  release.Notify();
  first.join();
  second.join();
}

}  // namespace
}  // namespace hanabi
