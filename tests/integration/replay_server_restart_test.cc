// The real replay_server executable on 127.0.0.1 with a port picked at run time: insert,
// update priorities, stop it with SIGTERM, restart it, and find every episode and priority.
#include <sched.h>
#include <signal.h>
#include <sys/mount.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <random>
#include <sstream>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/message_differencer.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/replay_service.grpc.pb.h"
#include "tests/child_process.h"
#include "tests/episode_fixtures.h"
#include "tests/replay_test_client.h"

namespace hanabi {
namespace {

using test_support::ChildProcess;

class ReplayServerProcess {
 public:
  // Its port file and log in `dir`, its checkpoint and write-ahead log in `checkpoint_dir`.
  explicit ReplayServerProcess(const std::string& dir, std::string checkpoint_dir = "")
      : dir_(dir), checkpoint_dir_(checkpoint_dir.empty() ? dir : std::move(checkpoint_dir)) {}
  void Start() {
    const std::string port_file = dir_ + "/port";
    std::remove(port_file.c_str());
    auto child = ChildProcess::Start(
        {REPLAY_SERVER_BINARY, "--listen=127.0.0.1:0", "--port_file=" + port_file, SetFlag()},
        dir_ + "/replay_server.log");
    ASSERT_TRUE(child.ok()) << child.status();
    child_.emplace(*std::move(child));
    auto port = test_support::WaitForPort(port_file, absl::Seconds(30));
    ASSERT_TRUE(port.ok()) << port.status() << " (see " << dir_ << "/replay_server.log)";
    const int p = *port;
    stub_ = hanabi_sad::ReplayService::NewStub(
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", p), grpc::InsecureChannelCredentials()));
  }
  void Kill() {
    child_->Signal(SIGKILL);
    (void)child_->Wait(absl::Seconds(30));
  }
  int Stop() {
    child_->Signal(SIGTERM);
    auto code = child_->Wait(absl::Seconds(30));
    EXPECT_TRUE(code.ok()) << code.status();
    return code.ok() ? *code : -1;
  }
  hanabi_sad::ReplayService::Stub& stub() { return *stub_; }
  // One line of `replay_server --list_episodes`.
  struct Listed {
    uint64_t key = 0;
    std::string actor_id;
    std::string incarnation;
    double priority = 0;
    std::string digest;
  };
  // What `replay_server --list_episodes` prints (the server must not be running), by the
  // episodes' sequence numbers.
  std::map<uint64_t, Listed> ListEpisodes() {
    const std::string out = dir_ + "/list_episodes.txt";
    std::remove(out.c_str());
    auto child = ChildProcess::Start({REPLAY_SERVER_BINARY, "--list_episodes", SetFlag()}, out);
    EXPECT_TRUE(child.ok()) << child.status();
    if (!child.ok()) return {};
    auto code = child->Wait(absl::Seconds(30));
    EXPECT_TRUE(code.ok() && *code == 0) << "see " << out;
    std::map<uint64_t, Listed> listed;
    std::ifstream in(out);
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '[') continue;  // the log, on stderr
      std::istringstream fields(line);
      uint64_t sequence;
      Listed l;
      EXPECT_TRUE(fields >> l.key >> l.actor_id >> l.incarnation >> sequence >> l.priority >>
                  l.digest)
          << line;
      listed[sequence] = l;
    }
    return listed;
  }

 private:
  std::string SetFlag() const {
    return "--set=game.preset=Hanabi-Small,replay.capacity=256,replay.min_size_to_sample=1,"
           "replay.checkpoint_path=" +
           checkpoint_dir_ + "/replay.ckpt";
  }

  std::string dir_;
  std::string checkpoint_dir_;
  std::optional<ChildProcess> child_;
  std::unique_ptr<hanabi_sad::ReplayService::Stub> stub_;
};

// key -> (probability, episode) over many sampled batches.
std::map<uint64_t, std::pair<double, hanabi_sad::Episode>> SampleAll(
    hanabi_sad::ReplayService::Stub& stub) {
  grpc::ClientContext context;
  hanabi_sad::SampleEpisodesRequest request;
  request.set_batch_size(64);
  request.set_max_batches(20);
  auto reader = stub.SampleEpisodes(&context, request);
  hanabi_sad::SampleEpisodesResponse response;
  std::map<uint64_t, std::pair<double, hanabi_sad::Episode>> seen;
  while (reader->Read(&response)) {
    for (const auto& s : response.episodes()) seen[s.key()] = {s.probability(), s.episode()};
  }
  EXPECT_TRUE(reader->Finish().ok());
  return seen;
}

// SIGTERM: the final checkpoint holds every episode, under its key, with its priority; the
// restarted server serves them unchanged with the same sampling probabilities.
TEST(ReplayServerRestartTest, EveryEpisodeAndPriorityIsRestoredAfterSigterm) {
  const std::string dir = ::testing::TempDir() + "/replay_restart";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  auto config = ResolveRunConfig(
      "", {"game.preset=Hanabi-Small", "replay.capacity=256", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(config.ok());
  auto env = CreateEnvironment(config->game(), 3);
  ASSERT_TRUE(env.ok());
  std::mt19937_64 rng(4);

  ReplayServerProcess server(dir);
  ASSERT_NO_FATAL_FAILURE(server.Start());
  constexpr int kEpisodes = 40;
  std::vector<hanabi_sad::Episode> episodes;
  for (int i = 0; i < kEpisodes; ++i) {
    episodes.push_back(test_support::RecordRandomEpisode(env->get(), &rng, "actor", i));
  }
  ASSERT_TRUE(test_support::InsertAll(server.stub(), episodes).ok());
  auto priority_of = [](uint64_t key) { return 0.25 + static_cast<double>(key % 7); };
  {
    grpc::ClientContext context;
    hanabi_sad::UpdatePrioritiesRequest request;
    for (int k = 0; k < kEpisodes; ++k) {
      request.add_keys(k);
      request.add_priorities(priority_of(k));
    }
    hanabi_sad::UpdatePrioritiesResponse response;
    ASSERT_TRUE(server.stub().UpdatePriorities(&context, request, &response).ok());
    EXPECT_EQ(response.updated(), kEpisodes);
  }
  const auto before = SampleAll(server.stub());
  EXPECT_EQ(server.Stop(), 0);

  // Every episode, exactly: its key (inserted in order, so key = sequence) and its priority.
  const auto listed = server.ListEpisodes();
  ASSERT_EQ(listed.size(), static_cast<size_t>(kEpisodes));
  for (const auto& [sequence, l] : listed) {
    EXPECT_EQ(l.key, sequence);
    EXPECT_EQ(l.actor_id, "actor");
    EXPECT_EQ(l.priority, priority_of(l.key)) << "key " << l.key;
  }

  ASSERT_NO_FATAL_FAILURE(server.Start());
  {
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse stats;
    ASSERT_TRUE(server.stub().GetStats(&context, {}, &stats).ok());
    EXPECT_EQ(stats.stats().size(), kEpisodes);
  }
  const auto after = SampleAll(server.stub());
  EXPECT_GE(after.size(), before.size() / 2);
  for (const auto& [key, value] : after) {
    ASSERT_LT(key, static_cast<uint64_t>(kEpisodes));
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(value.second, episodes[key]))
        << "episode " << key << " changed across the restart";
    if (before.count(key)) {
      EXPECT_NEAR(value.first, before.at(key).first, 1e-12) << key;
    }
  }
  EXPECT_EQ(server.Stop(), 0);
}

// SIGKILL: no final checkpoint. Every acknowledged episode comes back from the write-ahead
// log, with its key.
TEST(ReplayServerRestartTest, EveryAcknowledgedEpisodeSurvivesSigkill) {
  const std::string dir = ::testing::TempDir() + "/replay_sigkill";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  auto config = ResolveRunConfig("", {"game.preset=Hanabi-Small"});
  ASSERT_TRUE(config.ok());
  auto env = CreateEnvironment(config->game(), 3);
  std::mt19937_64 rng(8);
  ReplayServerProcess server(dir);
  ASSERT_NO_FATAL_FAILURE(server.Start());
  constexpr int kEpisodes = 60;
  std::vector<hanabi_sad::Episode> episodes;
  for (int i = 0; i < kEpisodes; ++i) {
    episodes.push_back(test_support::RecordRandomEpisode(env->get(), &rng, "killed", i));
  }
  // No checkpoint before the kill (the interval is 10 minutes): the log alone holds them.
  ASSERT_TRUE(test_support::InsertAll(server.stub(), episodes).ok());
  server.Kill();
  EXPECT_FALSE(std::filesystem::exists(dir + "/replay.ckpt")) << "no checkpoint was written";
  // The audit tool sees what the restart will: every one, from the log alone.
  const auto listed = server.ListEpisodes();
  ASSERT_EQ(listed.size(), static_cast<size_t>(kEpisodes));
  for (const auto& [sequence, l] : listed) {
    EXPECT_LT(sequence, static_cast<uint64_t>(kEpisodes));
    EXPECT_EQ(l.actor_id, "killed");
  }

  ASSERT_NO_FATAL_FAILURE(server.Start());
  {
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse stats;
    ASSERT_TRUE(server.stub().GetStats(&context, {}, &stats).ok());
    EXPECT_EQ(stats.stats().size(), kEpisodes);
  }
  // Every one by its identity: a resend is a duplicate with its old key.
  std::vector<hanabi_sad::InsertResult> results;
  ASSERT_TRUE(test_support::InsertAll(server.stub(), episodes, &results).ok());
  ASSERT_EQ(results.size(), static_cast<size_t>(kEpisodes));
  for (int i = 0; i < kEpisodes; ++i) {
    EXPECT_TRUE(results[i].duplicate()) << i;
    EXPECT_EQ(results[i].key(), static_cast<uint64_t>(i));
  }
  // The log was folded into a checkpoint at start.
  EXPECT_TRUE(std::filesystem::exists(dir + "/replay.ckpt"));
  EXPECT_EQ(server.Stop(), 0);
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream bytes;
  bytes << in.rdbuf();
  return bytes.str();
}

int64_t ReplaySize(hanabi_sad::ReplayService::Stub& stub) {
  grpc::ClientContext context;
  hanabi_sad::GetStatsResponse stats;
  EXPECT_TRUE(stub.GetStats(&context, {}, &stats).ok());
  return stats.stats().size();
}

// A full disk. The checkpoint and the write-ahead log live on a 128 KiB tmpfs, mounted in a
// mount namespace of this test's own (private, so nothing outside sees it; skipped without the
// right to mount), with ballast taking most of it. The server must refuse to acknowledge what
// it cannot log, stay up, keep its old checkpoint when the final one does not fit, start on the
// full disk, and once there is room take the refused episode again and lose nothing.
TEST(ReplayServerRestartTest, AFullDiskRefusesToAcknowledgeAndLosesNothing) {
  const std::string dir = ::testing::TempDir() + "/replay_full_disk";
  const std::string disk = dir + "/disk";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(disk);
  if (unshare(CLONE_NEWNS) != 0) GTEST_SKIP() << "no mount namespace: " << strerror(errno);
  if (mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) {
    GTEST_SKIP() << "cannot make mounts private: " << strerror(errno);
  }
  if (mount("tmpfs", disk.c_str(), "tmpfs", 0, "size=128k") != 0) {
    GTEST_SKIP() << "cannot mount a tmpfs: " << strerror(errno);
  }
  absl::Cleanup unmount = [&] { umount2(disk.c_str(), MNT_DETACH); };
  std::ofstream(disk + "/ballast", std::ios::binary) << std::string(96 << 10, 'x');

  auto config = ResolveRunConfig("", {"game.preset=Hanabi-Small"});
  ASSERT_TRUE(config.ok());
  auto env = CreateEnvironment(config->game(), 3);
  std::mt19937_64 rng(9);
  uint64_t sequence = 0;
  auto next = [&] {
    return test_support::RecordRandomEpisode(env->get(), &rng, "full", sequence++);
  };
  ReplayServerProcess server(dir, disk);

  // A first checkpoint, while there is room.
  ASSERT_NO_FATAL_FAILURE(server.Start());
  ASSERT_TRUE(test_support::InsertAll(server.stub(), {next(), next(), next()}).ok());
  ASSERT_EQ(server.Stop(), 0);
  const std::string first_checkpoint = ReadFile(disk + "/replay.ckpt");
  ASSERT_FALSE(first_checkpoint.empty());

  // Fill the disk one episode at a time until the server refuses one.
  ASSERT_NO_FATAL_FAILURE(server.Start());
  int64_t acknowledged = 3;
  hanabi_sad::Episode refused;
  absl::Status status;
  while (acknowledged < 250) {
    refused = next();
    status = test_support::InsertAll(server.stub(), {refused});
    if (!status.ok()) break;
    ++acknowledged;
  }
  ASSERT_FALSE(status.ok()) << "the disk did not fill with " << acknowledged << " episodes";
  EXPECT_THAT(std::string(status.message()), ::testing::HasSubstr("No space left on device"));
  EXPECT_GT(acknowledged, 10);
  // Up, and refusing again while the disk is full.
  EXPECT_FALSE(test_support::InsertAll(server.stub(), {refused}).ok());
  EXPECT_EQ(ReplaySize(server.stub()), acknowledged + 1) << "the refused episode is held, unlogged";

  // The final checkpoint does not fit: an error, the old checkpoint as it was, no temporary.
  EXPECT_NE(server.Stop(), 0);
  EXPECT_EQ(ReadFile(disk + "/replay.ckpt"), first_checkpoint);
  EXPECT_FALSE(std::filesystem::exists(disk + "/replay.ckpt.tmp"));
  EXPECT_THAT(ReadFile(dir + "/replay_server.log"),
              ::testing::HasSubstr("No space left on device"));

  // Started on the full disk: everything acknowledged is back (folding it into a checkpoint
  // does not fit, which is not fatal), and the refused episode is still refused.
  ASSERT_NO_FATAL_FAILURE(server.Start());
  EXPECT_EQ(ReplaySize(server.stub()), acknowledged);
  EXPECT_FALSE(test_support::InsertAll(server.stub(), {refused}).ok());
  {
    // The failed fold is in the stats, with the log it keeps.
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse stats;
    ASSERT_TRUE(server.stub().GetStats(&context, {}, &stats).ok());
    EXPECT_GE(stats.stats().checkpoints_failed(), 1);
    EXPECT_GE(stats.stats().checkpoint_failures_in_a_row(), 1);
    EXPECT_THAT(stats.stats().last_checkpoint_error(),
                ::testing::HasSubstr("No space left on device"));
    EXPECT_GT(stats.stats().log_bytes(), 0);
    EXPECT_TRUE(stats.stats().store_error().empty()) << "a full disk breaks nothing";
  }

  // Room again, the server running on: the refused episode resent and a new one are taken, and
  // survive a SIGKILL (the refused write's part-record was cut away, so they follow whole
  // records in the log).
  std::filesystem::remove(disk + "/ballast");
  ASSERT_TRUE(test_support::InsertAll(server.stub(), {refused, next()}).ok());
  server.Kill();
  ASSERT_NO_FATAL_FAILURE(server.Start());
  EXPECT_EQ(ReplaySize(server.stub()), acknowledged + 2);
  EXPECT_EQ(server.Stop(), 0);
}

}  // namespace
}  // namespace hanabi
