// TLS and tokens end to end: a real TLS server on 127.0.0.1 with certificates and tokens from
// deploy/make_certs.sh, called by clients with the right and the wrong credentials.
#include "common/rpc/grpc_security.h"

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/replay_service.grpc.pb.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

// GetStats needs the learner's token, GetConfig any token: enough to see every path.
// UpdatePriorities checks nothing itself: only the credentials' processor guards it, which the
// calls that reach it count.
class GuardedService final : public hanabi_sad::ReplayService::Service {
 public:
  explicit GuardedService(const Security* security) : security_(security) {}
  static MethodRoles Roles() {
    return {{"/hanabi_sad.ReplayService/GetStats", {Role::kLearner}},
            {"/hanabi_sad.ReplayService/UpdatePriorities", {Role::kLearner}},
            {"/hanabi_sad.ReplayService/GetConfig", {Role::kActor, Role::kLearner}}};
  }
  grpc::Status UpdatePriorities(grpc::ServerContext*, const hanabi_sad::UpdatePrioritiesRequest*,
                                hanabi_sad::UpdatePrioritiesResponse*) override {
    ++reached_;
    return grpc::Status::OK;
  }
  std::atomic<int> reached_{0};
  grpc::Status GetStats(grpc::ServerContext* context, const hanabi_sad::GetStatsRequest*,
                        hanabi_sad::GetStatsResponse* response) override {
    if (auto s = security_->CheckCaller(*context, {Role::kLearner}); !s.ok()) return s;
    response->mutable_stats()->set_size(7);
    return grpc::Status::OK;
  }
  grpc::Status GetConfig(grpc::ServerContext* context, const hanabi_sad::GetConfigRequest*,
                         hanabi_sad::GetConfigResponse*) override {
    return security_->CheckCaller(*context, {Role::kActor, Role::kLearner, Role::kViewer});
  }

 private:
  const Security* security_;
};

std::string MakeSecrets(const std::string& name) {
  const std::string dir =
      (std::filesystem::path(testing::TempDir()) / absl::StrCat("secrets-", name)).string();
  std::filesystem::remove_all(dir);
  const std::string command =
      absl::StrCat(HANABI_SOURCE_DIR, "/deploy/make_certs.sh ", dir, " >/dev/null");
  EXPECT_EQ(std::system(command.c_str()), 0) << command;
  return dir;
}

class GrpcSecurityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    secrets_ = new std::string(MakeSecrets("run"));
    other_ = new std::string(MakeSecrets("other"));
  }
  static void TearDownTestSuite() {
    delete secrets_;
    delete other_;
  }

  void SetUp() override {
    security_ = *Security::Create(*secrets_, false);
    auto credentials = security_.ServerCredentials(
        "test", "127.0.0.1:0", {Role::kActor, Role::kLearner}, GuardedService::Roles());
    ASSERT_TRUE(credentials.ok()) << credentials.status();
    service_ = std::make_unique<GuardedService>(&security_);
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", *credentials, &port_);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(port_, 0);
  }
  void TearDown() override { server_->Shutdown(); }

  std::unique_ptr<hanabi_sad::ReplayService::Stub> Client(
      std::shared_ptr<grpc::ChannelCredentials> credentials) {
    return hanabi_sad::ReplayService::NewStub(
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", port_), credentials));
  }
  std::unique_ptr<hanabi_sad::ReplayService::Stub> Client(const std::string& dir, Role as) {
    auto credentials = Security::Create(dir, false)->ChannelCredentials(as);
    EXPECT_TRUE(credentials.ok()) << credentials.status();
    return Client(*credentials);
  }
  static grpc::Status Stats(hanabi_sad::ReplayService::Stub& stub) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    hanabi_sad::GetStatsResponse response;
    return stub.GetStats(&context, {}, &response);
  }

  static std::string* secrets_;
  static std::string* other_;
  Security security_;
  std::unique_ptr<GuardedService> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
};

std::string* GrpcSecurityTest::secrets_ = nullptr;
std::string* GrpcSecurityTest::other_ = nullptr;

TEST_F(GrpcSecurityTest, TheRightCaAndTokenWork) {
  auto learner = Client(*secrets_, Role::kLearner);
  EXPECT_TRUE(Stats(*learner).ok());
  grpc::ClientContext context;
  hanabi_sad::GetConfigResponse config;
  auto actor = Client(*secrets_, Role::kActor);
  EXPECT_TRUE(actor->GetConfig(&context, {}, &config).ok());
}

TEST_F(GrpcSecurityTest, AnotherRolesTokenIsPermissionDeniedNamingTheTokenNeeded) {
  auto actor = Client(*secrets_, Role::kActor);
  const grpc::Status s = Stats(*actor);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(s.error_message(), HasSubstr("needs the learner token, not the actor token"));
  EXPECT_TRUE(IsPermanentRefusal(s));
}

TEST_F(GrpcSecurityTest, RefusedCallsNeverReachTheirHandler) {
  // Checked from the headers by the credentials' processor: neither a call without a token
  // nor one with another role's reaches the handler (whose request gRPC would have read and
  // parsed first, however large).
  grpc::SslCredentialsOptions tls;
  std::ifstream ca(*secrets_ + "/ca.pem");
  tls.pem_root_certs.assign(std::istreambuf_iterator<char>(ca), {});
  hanabi_sad::UpdatePrioritiesRequest large;
  for (int i = 0; i < 1000000; ++i) large.add_keys(i);
  for (auto* stub :
       {Client(grpc::SslCredentials(tls)).release(), Client(*secrets_, Role::kActor).release()}) {
    std::unique_ptr<hanabi_sad::ReplayService::Stub> owned(stub);
    grpc::ClientContext context;
    hanabi_sad::UpdatePrioritiesResponse response;
    const grpc::Status s = owned->UpdatePriorities(&context, large, &response);
    EXPECT_TRUE(s.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
                s.error_code() == grpc::StatusCode::PERMISSION_DENIED)
        << s.error_message();
  }
  EXPECT_EQ(service_->reached_, 0);
  auto learner = Client(*secrets_, Role::kLearner);
  grpc::ClientContext context;
  hanabi_sad::UpdatePrioritiesResponse response;
  EXPECT_TRUE(learner->UpdatePriorities(&context, large, &response).ok());
  EXPECT_EQ(service_->reached_, 1);
}

TEST_F(GrpcSecurityTest, TheRoleIsEachCallsNotTheConnections) {
  // One connection, each call with a token of its own: a connection once authenticated as the
  // learner does not make a later call with the actor's token the learner's.
  grpc::SslCredentialsOptions tls;
  std::ifstream ca(*secrets_ + "/ca.pem");
  tls.pem_root_certs.assign(std::istreambuf_iterator<char>(ca), {});
  auto stub = Client(grpc::SslCredentials(tls));
  auto token = [](const std::string& file) {
    std::ifstream in(*secrets_ + "/" + file);
    std::string t;
    in >> t;
    return t;
  };
  auto stats_as = [&](const std::string& file) {
    grpc::ClientContext context;
    context.set_credentials(grpc::AccessTokenCredentials(token(file)));
    hanabi_sad::GetStatsResponse response;
    return stub->GetStats(&context, {}, &response).error_code();
  };
  EXPECT_EQ(stats_as("learner.token"), grpc::StatusCode::OK);
  EXPECT_EQ(stats_as("actor.token"), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(stats_as("learner.token"), grpc::StatusCode::OK);
}

TEST_F(GrpcSecurityTest, NoTokenAndAWrongTokenAreRefused) {
  grpc::SslCredentialsOptions tls;
  std::ifstream ca(*secrets_ + "/ca.pem");
  tls.pem_root_certs.assign(std::istreambuf_iterator<char>(ca), {});
  auto no_token = Client(grpc::SslCredentials(tls));
  grpc::Status s = Stats(*no_token);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(s.error_message(), HasSubstr("no token"));

  auto wrong = Client(grpc::CompositeChannelCredentials(
      grpc::SslCredentials(tls), grpc::AccessTokenCredentials("not-the-token-at-all-0123")));
  s = Stats(*wrong);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_THAT(s.error_message(), HasSubstr("wrong token"));
}

TEST_F(GrpcSecurityTest, APlainClientAndAnotherCaCannotConnect) {
  auto plain = Client(grpc::InsecureChannelCredentials());
  EXPECT_EQ(Stats(*plain).error_code(), grpc::StatusCode::UNAVAILABLE);
  // Certificates of another run's CA: the handshake fails before any token is sent.
  auto other = Client(*other_, Role::kLearner);
  const grpc::Status s = Stats(*other);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
}

TEST_F(GrpcSecurityTest, AuthorizesHttpHeadersByRole) {
  std::ifstream in(*secrets_ + "/actor.token");
  std::string token;
  in >> token;
  const std::vector<Role> actors = {Role::kActor};
  const std::vector<Role> readers = {Role::kViewer, Role::kLearner};
  EXPECT_TRUE(security_.CheckCallerHeader("Bearer " + token, actors).ok());
  const absl::Status other_role = security_.CheckCallerHeader("Bearer " + token, readers);
  EXPECT_EQ(other_role.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(other_role.message(), HasSubstr("not the actor token"));
  EXPECT_TRUE(absl::IsUnauthenticated(security_.CheckCallerHeader(token, actors)));
  EXPECT_TRUE(
      absl::IsUnauthenticated(security_.CheckCallerHeader("Bearer " + token + "x", actors)));
  EXPECT_TRUE(absl::IsUnauthenticated(security_.CheckCallerHeader("", actors)));
}

TEST(SecurityTest, RefusesNonLoopbackWithoutSecretsUnlessInsecure) {
  Security off = *Security::Create("", false);
  auto refused = off.ServerCredentials("replay.listen_address", "0.0.0.0:7100", {});
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(refused.status().message(), HasSubstr("replay.listen_address is 0.0.0.0:7100"));
  EXPECT_THAT(refused.status().message(), HasSubstr("--insecure"));
  EXPECT_TRUE(off.ServerCredentials("x", "127.0.0.1:7100", {}).ok());
  EXPECT_TRUE(off.CheckListen("x", "[::1]:7280").ok());
  Security insecure = *Security::Create("", true);
  EXPECT_TRUE(insecure.ServerCredentials("x", "0.0.0.0:7100", {}).ok());
  EXPECT_TRUE(off.CheckCaller(grpc::ServerContext(), {Role::kLearner}).ok());
}

TEST(SecurityTest, NamesWhatIsMissing) {
  EXPECT_EQ(Security::Create("/no/such/dir", false).status().code(), absl::StatusCode::kNotFound);
  const std::string dir = (std::filesystem::path(testing::TempDir()) / "half-secrets").string();
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/actor.token") << "short\n";
  Security half = *Security::Create(dir, false);
  auto missing = half.ServerCredentials("x", "127.0.0.1:0", {Role::kLearner});
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("learner.token"));
  auto short_token = half.ChannelCredentials(Role::kActor);
  EXPECT_FALSE(short_token.ok());  // ca.pem is missing first
  std::ofstream(dir + "/ca.pem") << "x";
  short_token = half.ChannelCredentials(Role::kActor);
  EXPECT_EQ(short_token.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(short_token.status().message(), HasSubstr("actor.token must hold one token"));
}

TEST(SecurityTest, KnowsLoopbackAddresses) {
  for (const char* address : {"127.0.0.1:1", "127.1.2.3:80", "[::1]:7100", "[0:0:0:0:0:0:0:1]:7100",
                              "unix:/tmp/socket"}) {
    EXPECT_TRUE(IsLoopbackAddress(address)) << address;
  }
  // Only literal addresses: a name resolves to whatever the machine says, and a name that
  // starts like one is no loopback at all.
  for (const char* address :
       {"0.0.0.0:7100", "[::]:7100", "198.18.0.1:7100", "learner:7200", "10.0.0.1:1",
        "localhost:7100", "127.example.com:80", "127.0.0.1.nip.io:80", "127.1:80", "[::1"}) {
    EXPECT_FALSE(IsLoopbackAddress(address)) << address;
  }
}

}  // namespace
}  // namespace hanabi
