// The fixture of the tests that run the whole system as separate processes on 127.0.0.1
// (ports picked at run time): the real replay_server, learner and actor executables, started
// and stopped by the fixture (also when a test fails), their logs in the test's directory.
// With secrets_ set (MakeSecrets) every process serves or dials TLS with tokens, and the
// fixture's own calls use the learner's token.
#ifndef HANABI_SAD_TESTS_INTEGRATION_SYSTEM_FIXTURE_H_
#define HANABI_SAD_TESTS_INTEGRATION_SYSTEM_FIXTURE_H_

#include <signal.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/rpc/grpc_security.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/learner_service.grpc.pb.h"
#include "proto/replay_service.grpc.pb.h"
#include "tests/child_process.h"

namespace hanabi {

using test_support::ChildProcess;

class SystemTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/system_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { StopAll(); }
  void StopAll() {
    for (auto* p : {&actor_, &learner_, &replay_}) {
      if (p->has_value() && (*p)->running()) {
        (*p)->Signal(SIGTERM);
        (void)(*p)->Wait(absl::Seconds(30));
      }
      p->reset();
    }
  }

  std::string Log(const std::string& name) {
    std::ifstream in(dir_ + "/" + name);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }
  int Port(const std::string& name) {
    auto port = test_support::WaitForPort(dir_ + "/" + name, absl::Seconds(60));
    EXPECT_TRUE(port.ok()) << port.status() << " (logs in " << dir_ << ")";
    return port.ok() ? *port : 0;
  }

  // The replay server on `listen` (port 0: any), checkpointing into the test directory.
  void StartReplay(const std::string& config, const std::string& set, const std::string& listen) {
    std::filesystem::remove(dir_ + "/replay.port");
    std::vector<std::string> argv = {
        REPLAY_SERVER_BINARY, "--config=" + config, "--listen=" + listen,
        "--port_file=" + dir_ + "/replay.port",
        absl::StrCat("--set=", set, ",replay.checkpoint_path=", dir_, "/replay.ckpt")};
    for (const std::string& flag : SecretsFlag()) argv.push_back(flag);
    auto child = ChildProcess::Start(argv, dir_ + "/replay.log");
    ASSERT_TRUE(child.ok()) << child.status();
    replay_.emplace(*std::move(child));
    replay_port_ = Port("replay.port");
  }
  // The learner on 127.0.0.1:`port` (0: any), its command after `wrapper` (prlimit, say).
  void StartLearner(const std::string& config, const std::string& set, int port = 0,
                    const std::vector<std::string>& wrapper = {}) {
    std::vector<std::string> argv = wrapper;
    for (std::string arg : {std::string(LEARNER_BINARY), "--config=" + config,
                            "--port_file=" + dir_ + "/learner.port",
        "--http_port_file=" + dir_ + "/http.port",
        absl::StrCat(
            "--set=", set, ",learner.listen_address=127.0.0.1:", port, ",",
            "learner.http_address=127.0.0.1:0,learner.replay_address=127.0.0.1:", replay_port_,
            ",learner.run_dir=", dir_, "/run,learner.checkpoint_dir=", dir_, "/checkpoints")}) {
      argv.push_back(std::move(arg));
    }
    for (const std::string& flag : SecretsFlag()) argv.push_back(flag);
    auto child = ChildProcess::Start(argv, dir_ + "/learner.log");
    ASSERT_TRUE(child.ok()) << child.status();
    learner_.emplace(*std::move(child));
    learner_port_ = Port("learner.port");
    http_port_ = Port("http.port");
  }
  void StartActor(const std::string& extra) {
    std::vector<std::string> argv = {ACTOR_BINARY,
                                     absl::StrCat("--learner=127.0.0.1:", learner_port_),
                                     absl::StrCat("--replay=127.0.0.1:", replay_port_), extra};
    for (const std::string& flag : SecretsFlag()) argv.push_back(flag);
    auto child = ChildProcess::Start(argv, dir_ + "/actor.log");
    ASSERT_TRUE(child.ok()) << child.status();
    actor_.emplace(*std::move(child));
  }

  hanabi_sad::LearnerStatus LearnerStatus() {
    auto stub = hanabi_sad::LearnerService::NewStub(ChannelTo(learner_port_));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    hanabi_sad::GetStatusRequest request;
    request.set_include_actors(true);
    hanabi_sad::GetStatusResponse response;
    (void)stub->GetStatus(&context, request, &response);
    return response.status();
  }
  hanabi_sad::ReplayStats ReplayStats() {
    auto stub = hanabi_sad::ReplayService::NewStub(ChannelTo(replay_port_));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    hanabi_sad::GetStatsResponse response;
    (void)stub->GetStats(&context, {}, &response);
    return response.stats();
  }

  // `replay_server --list_episodes` on the test's store (no server may run on it): episode
  // identity ("actor_id incarnation sequence") -> content digest.
  std::map<std::string, std::string> ListEpisodes(const std::string& config,
                                                  const std::string& set) {
    const std::string out = dir_ + "/list_episodes.txt";
    auto child = ChildProcess::Start(
        {REPLAY_SERVER_BINARY, "--config=" + config, "--list_episodes",
         absl::StrCat("--set=", set, ",replay.checkpoint_path=", dir_, "/replay.ckpt")},
        out);
    EXPECT_TRUE(child.ok()) << child.status();
    std::map<std::string, std::string> listed;
    if (!child.ok()) return listed;
    auto code = child->Wait(absl::Seconds(60));
    EXPECT_TRUE(code.ok() && *code == 0) << Log("list_episodes.txt");
    std::istringstream lines(Log("list_episodes.txt"));
    std::string line;
    while (std::getline(lines, line)) {
      if (line.empty() || line[0] == '[') continue;  // the log
      std::istringstream fields(line);
      std::string key, actor_id, incarnation, sequence, priority, digest;
      if (fields >> key >> actor_id >> incarnation >> sequence >> priority >> digest) {
        listed[absl::StrCat(actor_id, " ", incarnation, " ", sequence)] = digest;
      }
    }
    return listed;
  }

  // deploy/make_certs.sh into the test's directory; from now on every process started gets
  // --secrets, and the fixture's calls go over TLS with the learner's token.
  void MakeSecrets() {
    secrets_ = dir_ + "/secrets";
    const std::string command =
        absl::StrCat(HANABI_SOURCE_DIR, "/deploy/make_certs.sh ", secrets_, " >/dev/null");
    ASSERT_EQ(std::system(command.c_str()), 0) << command;
  }
  // "--secrets=DIR", or nothing.
  std::vector<std::string> SecretsFlag() const {
    if (secrets_.empty()) return {};
    return {"--secrets=" + secrets_};
  }
  std::shared_ptr<grpc::Channel> ChannelTo(int port) const {
    std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
    if (!secrets_.empty()) {
      credentials = *(*Security::Create(secrets_, false)).ChannelCredentials(Role::kLearner);
    }
    return grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), credentials);
  }

  std::string dir_;
  std::string secrets_;
  int replay_port_ = 0, learner_port_ = 0, http_port_ = 0;
  std::optional<ChildProcess> replay_, learner_, actor_;
};

}  // namespace hanabi

#endif  // HANABI_SAD_TESTS_INTEGRATION_SYSTEM_FIXTURE_H_
