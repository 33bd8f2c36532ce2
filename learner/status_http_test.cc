// StatusHttpServer on 127.0.0.1 with a port picked at run time, queried with httplib's client.
#include "learner/status_http.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <fstream>
#include <memory>
#include <vector>
#include <sstream>
#include <string>
#include <thread>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "absl/time/clock.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "learner/dashboard_page.h"
#include "learner/status_format.h"
#include "nlohmann/json.hpp"
#include "tests/http_clients.h"

namespace hanabi::learner {
namespace {

using ::testing::HasSubstr;

class StatusHttpServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    status_.set_updates(7);
    status_.set_loss(0.25);
    status_.add_actors()->set_actor_id("a0");
    auto server = StatusHttpServer::Create(
        "127.0.0.1:0", [this] { return status_; },
        [](int64_t from) { return absl::StrCat("{\"from\": ", from, "}"); });
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    ASSERT_GT(server_->port(), 0);
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client_->set_connection_timeout(5);
    client_->set_read_timeout(5);
  }

  httplib::Result Get(const std::string& path) {
    httplib::Result result = client_->Get(path.c_str());
    EXPECT_TRUE(result) << path << ": " << httplib::to_string(result.error());
    return result;
  }

  hanabi_sad::LearnerStatus status_;  // read by the server's workers, set before they start
  std::unique_ptr<StatusHttpServer> server_;
  std::unique_ptr<httplib::Client> client_;
};

TEST_F(StatusHttpServerTest, ServesTheStatusAsJson) {
  httplib::Result result = Get("/status");
  ASSERT_TRUE(result);
  EXPECT_EQ(result->status, 200);
  EXPECT_EQ(result->get_header_value("Content-Type"), "application/json");
  EXPECT_EQ(result->body, StatusJson(status_));
  const nlohmann::json json = nlohmann::json::parse(result->body);
  EXPECT_EQ(json["updates"], "7");
  EXPECT_EQ(json["actors"][0]["actor_id"], "a0");
}

TEST_F(StatusHttpServerTest, ServesTheMetricsAsPrometheusText) {
  httplib::Result result = Get("/metrics");
  ASSERT_TRUE(result);
  EXPECT_EQ(result->status, 200);
  EXPECT_EQ(result->get_header_value("Content-Type"), "text/plain; version=0.0.4");
  EXPECT_EQ(result->body, PrometheusText(status_));
  EXPECT_THAT(result->body, HasSubstr("\nhanabi_learner_updates 7\n"));
}

TEST_F(StatusHttpServerTest, ServesTheDashboardAtTheRoot) {
  httplib::Result result = Get("/");
  ASSERT_TRUE(result);
  EXPECT_EQ(result->status, 200);
  EXPECT_EQ(result->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_EQ(result->body, DashboardPage());
  EXPECT_THAT(result->body, HasSubstr("<script src=\"/dygraph.min.js\"></script>"));
  EXPECT_THAT(result->body, HasSubstr("fetch(\"/history?from=\""));
}

TEST_F(StatusHttpServerTest, ServesTheHistoryFromTheIndexAsked) {
  httplib::Result all = Get("/history");
  ASSERT_TRUE(all);
  EXPECT_EQ(all->status, 200);
  EXPECT_EQ(all->get_header_value("Content-Type"), "application/json");
  EXPECT_EQ(all->body, "{\"from\": 0}");
  httplib::Result rest = Get("/history?from=12");
  ASSERT_TRUE(rest);
  EXPECT_EQ(rest->body, "{\"from\": 12}");
  for (const char* bad : {"/history?from=-1", "/history?from=x", "/history?from="}) {
    httplib::Result result = Get(bad);
    ASSERT_TRUE(result);
    EXPECT_EQ(result->status, 400) << bad;
    EXPECT_THAT(result->body, HasSubstr("record index")) << bad;
  }
}

TEST(StatusHttpServerHistoryTest, AnswersHistoryWith404WithoutARunDir) {
  auto server = StatusHttpServer::Create(
      "127.0.0.1:0", [] { return hanabi_sad::LearnerStatus(); }, nullptr);
  ASSERT_TRUE(server.ok()) << server.status();
  httplib::Client client("127.0.0.1", (*server)->port());
  httplib::Result result = client.Get("/history");
  ASSERT_TRUE(result) << httplib::to_string(result.error());
  EXPECT_EQ(result->status, 404);
  EXPECT_THAT(result->body, HasSubstr("learner.run_dir"));
}

TEST(StatusHttpServerTokenTest, DataNeedsAnAcceptedTokenOfARoleThatMayReadIt) {
  HttpSecurity security;
  security.authorize = [](const std::string& header) {
    if (header == "Bearer viewer") return absl::OkStatus();
    if (header == "Bearer actor") return absl::PermissionDeniedError("not the actor token");
    return absl::UnauthenticatedError(header.empty() ? "no token" : "wrong token");
  };
  auto server = StatusHttpServer::Create(
      "127.0.0.1:0", [] { return hanabi_sad::LearnerStatus(); },
      [](int64_t) { return std::string("{}"); }, security);
  ASSERT_TRUE(server.ok()) << server.status();
  httplib::Client client("127.0.0.1", (*server)->port());
  for (const char* path : {"/status", "/metrics", "/history"}) {
    auto refused = client.Get(path);
    ASSERT_TRUE(refused) << path;
    EXPECT_EQ(refused->status, 401) << path;
    EXPECT_NE(refused->body.find("Authorization: Bearer"), std::string::npos) << path;
    auto wrong = client.Get(path, {{"Authorization", "Bearer wrong"}});
    EXPECT_EQ(wrong->status, 401) << path;
    auto other_role = client.Get(path, {{"Authorization", "Bearer actor"}});
    EXPECT_EQ(other_role->status, 403) << path;
    EXPECT_THAT(other_role->body, HasSubstr("not the actor token")) << path;
    auto right = client.Get(path, {{"Authorization", "Bearer viewer"}});
    EXPECT_EQ(right->status, 200) << path;
  }
  auto page = client.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200) << "the page holds no data";
  // It sends the token its token script finds in its address's fragment; the script is open.
  EXPECT_THAT(page->body, HasSubstr("<script src=\"/page_token.js\">"));
  EXPECT_THAT(page->body, HasSubstr("headers: AUTH_HEADERS"));
  auto script = client.Get("/page_token.js");
  ASSERT_TRUE(script);
  EXPECT_EQ(script->status, 200);
  EXPECT_THAT(script->body, HasSubstr("\"Authorization\": \"Bearer \" + PAGE_TOKEN"));
}

TEST_F(StatusHttpServerTest, SixteenSlowClientsDoNotStarveIt) {
  // Twice the workers: before, eight held every worker as long as they trickled bytes.
  std::vector<std::unique_ptr<test_support::SlowHttpClient>> slow;
  for (int i = 0; i < 16; ++i) {
    slow.push_back(std::make_unique<test_support::SlowHttpClient>(server_->port()));
    ASSERT_TRUE(slow.back()->connected());
  }
  absl::SleepFor(absl::Milliseconds(500));  // all of them connected and trickling by now
  const absl::Time start = absl::Now();
  httplib::Result result = Get("/status");
  ASSERT_TRUE(result) << "starved by two slow clients";
  EXPECT_EQ(result->status, 200);
  EXPECT_LT(absl::Now() - start, absl::Seconds(4));
}

TEST_F(StatusHttpServerTest, RefusesALargeRequestBody) {
  const std::string body(StatusHttpServer::kMaxPayloadBytes + 1, 'x');
  httplib::Result result = client_->Post("/status", body, "text/plain");
  ASSERT_TRUE(result) << httplib::to_string(result.error());
  EXPECT_EQ(result->status, 413);
}

TEST_F(StatusHttpServerTest, ServesTheChartingLibraryFromDebiansPackage) {
  for (const auto& [name, type] :
       {std::pair<std::string, std::string>{"dygraph.min.js", "text/javascript"},
        {"dygraph.min.css", "text/css"}}) {
    httplib::Result result = Get("/" + name);
    ASSERT_TRUE(result);
    const std::string path = absl::StrCat(kDygraphsDir, "/", name);
    std::ifstream in(path, std::ios::binary);
    if (in) {  // deploy/setup.sh installs libjs-dygraphs
      std::ostringstream bytes;
      bytes << in.rdbuf();
      EXPECT_EQ(result->status, 200) << name;
      EXPECT_EQ(result->get_header_value("Content-Type"), type) << name;
      EXPECT_EQ(result->body, bytes.str()) << name;
    } else {
      EXPECT_EQ(result->status, 404) << name;
      EXPECT_THAT(result->body, HasSubstr("libjs-dygraphs")) << name;
    }
  }
}

TEST_F(StatusHttpServerTest, AnswersOtherPathsWith404NamingTheEndpoints) {
  for (const char* path : {"/index.html", "/status/x", "/metricsz", "/favicon.ico"}) {
    httplib::Result result = Get(path);
    ASSERT_TRUE(result);
    EXPECT_EQ(result->status, 404) << path;
    EXPECT_THAT(result->body, HasSubstr("/status")) << path;
    EXPECT_THAT(result->body, HasSubstr("/metrics")) << path;
  }
}

TEST_F(StatusHttpServerTest, RefusesAPortInUseNamingTheAddress) {
  const std::string address = absl::StrCat("127.0.0.1:", server_->port());
  auto second = StatusHttpServer::Create(
      address, [] { return hanabi_sad::LearnerStatus(); }, nullptr);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), absl::StatusCode::kUnavailable) << second.status();
  EXPECT_THAT(second.status().message(), HasSubstr(address));
}

TEST(StatusHttpServerAddressTest, RefusesAnAddressThatIsNotHostPort) {
  for (const char* address :
       {"", "127.0.0.1", "127.0.0.1:", ":8080", "127.0.0.1:http", "127.0.0.1:65536", "127.0.0.1:-1",
        "127.0.0.1: 80", "::1:80", "[::1]", "[]:80"}) {
    auto server = StatusHttpServer::Create(
        address, [] { return hanabi_sad::LearnerStatus(); }, nullptr);
    ASSERT_FALSE(server.ok()) << address;
    EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument)
        << address << ": " << server.status();
  }
}

TEST(StatusHttpServerAddressTest, RefusesAnAddressNotOfThisMachine) {
  // 192.0.2.0/24 is reserved for documentation (RFC 5737): numeric, so no name lookup, and no
  // machine's own address.
  auto server = StatusHttpServer::Create(
      "192.0.2.1:0", [] { return hanabi_sad::LearnerStatus(); }, nullptr);
  ASSERT_FALSE(server.ok());
  EXPECT_EQ(server.status().code(), absl::StatusCode::kUnavailable) << server.status();
  EXPECT_THAT(server.status().message(), HasSubstr("192.0.2.1:0"));
}

TEST(StatusHttpServerLifeTest, StopsWhenDestroyedRightAfterCreate) {
  // The destructor must not wait forever when the accept loop has not started yet.
  for (int i = 0; i < 20; ++i) {
    auto server = StatusHttpServer::Create(
        "127.0.0.1:0", [] { return hanabi_sad::LearnerStatus(); }, nullptr);
    ASSERT_TRUE(server.ok()) << server.status();
  }
}

TEST(StatusHttpServerLifeTest, StopsWithAKeepAliveConnectionStillOpen) {
  auto server = StatusHttpServer::Create(
      "127.0.0.1:0", [] { return hanabi_sad::LearnerStatus(); }, nullptr);
  ASSERT_TRUE(server.ok()) << server.status();
  httplib::Client client("127.0.0.1", (*server)->port());
  client.set_keep_alive(true);
  for (int i = 0; i < 3; ++i) {
    httplib::Result result = client.Get("/metrics");
    ASSERT_TRUE(result) << httplib::to_string(result.error());
    EXPECT_EQ(result->status, 200);
  }
  server->reset();  // the client's connection is still open
}

}  // namespace
}  // namespace hanabi::learner
