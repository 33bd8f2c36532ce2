// The real replay_server and learner executables on 127.0.0.1 (ports picked at run time): the
// learner waits for the replay server, trains from episodes a test client inserts, publishes
// new weights versions, and both stop cleanly on SIGTERM. A learner for another game refuses a
// replay server and exits with an error.
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/learner_service.grpc.pb.h"
#include "proto/replay_service.grpc.pb.h"
#include "tests/child_process.h"
#include "tests/episode_fixtures.h"
#include "tests/poll_until.h"
#include "tests/replay_test_client.h"

namespace hanabi {
namespace {

using test_support::ChildProcess;
using test_support::PollUntil;

const char* kGame = "game.preset=Hanabi-Very-Small";
const char* kSmall =
    "model.hidden_size=16,model.lstm_layers=1,learner.batch_size=8,learner.publish_interval=2,"
    "replay.capacity=512,replay.min_size_to_sample=16";

class Services : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/learner_it_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }

  int StartReplay(const std::string& game) {
    auto child = ChildProcess::Start(
        {REPLAY_SERVER_BINARY, "--listen=127.0.0.1:0", "--port_file=" + dir_ + "/replay.port",
         absl::StrCat("--set=", game, ",", kSmall)},
        dir_ + "/replay.log");
    EXPECT_TRUE(child.ok());
    replay_.emplace(*std::move(child));
    return ReadPort(dir_ + "/replay.port");
  }

  // `extra` is appended to the --set; `flags` follow it.
  void StartLearner(const std::string& game, int replay_port, const std::string& extra = "",
                    const std::vector<std::string>& flags = {}) {
    std::vector<std::string> argv = {
        LEARNER_BINARY, "--port_file=" + dir_ + "/learner.port",
        absl::StrCat("--set=", game, ",", kSmall, ",learner.listen_address=127.0.0.1:0,",
                     "learner.http_address=127.0.0.1:0,learner.eval_interval=0,",
                     "learner.checkpoint_dir=", dir_, "/checkpoints,",
                     "learner.replay_address=127.0.0.1:", replay_port, extra)};
    argv.insert(argv.end(), flags.begin(), flags.end());
    auto child = ChildProcess::Start(argv, dir_ + "/learner.log");
    EXPECT_TRUE(child.ok());
    learner_.emplace(*std::move(child));
  }

  int ReadPort(const std::string& path) {
    auto port = test_support::WaitForPort(path, absl::Seconds(60));
    EXPECT_TRUE(port.ok()) << port.status() << " (logs in " << dir_ << ")";
    return port.ok() ? *port : 0;
  }

  std::string Log(const std::string& name) {
    std::ifstream in(dir_ + "/" + name);
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }

  void InsertEpisodes(int replay_port, int n) {
    auto config = ResolveRunConfig("", {kGame});
    auto env = *CreateEnvironment(config->game(), 2);
    std::mt19937_64 rng(6);
    auto stub = hanabi_sad::ReplayService::NewStub(grpc::CreateChannel(
        absl::StrCat("127.0.0.1:", replay_port), grpc::InsecureChannelCredentials()));
    std::vector<hanabi_sad::Episode> episodes;
    for (int i = 0; i < n; ++i)
      episodes.push_back(test_support::RecordRandomEpisode(env.get(), &rng, "it", i));
    const absl::Status inserted = test_support::InsertAll(*stub, episodes);
    ASSERT_TRUE(inserted.ok()) << inserted;
  }

  std::string dir_;
  std::optional<ChildProcess> replay_;
  std::optional<ChildProcess> learner_;
};

TEST_F(Services, LearnerWaitsForTheReplayTrainsAndPublishesWeights) {
  // A learner whose replay server is not there waits, says so, and still stops cleanly.
  StartLearner(kGame, /*replay_port=*/1);  // nothing listens on port 1
  ASSERT_GT(ReadPort(dir_ + "/learner.port"), 0);
  PollUntil(
      absl::Seconds(30),
      [&] { return Log("learner.log").find("waiting for the replay server") != std::string::npos; },
      absl::Milliseconds(50));
  EXPECT_NE(Log("learner.log").find("waiting for the replay server"), std::string::npos);
  learner_->Signal(SIGTERM);
  ASSERT_EQ(*learner_->Wait(absl::Seconds(30)), 0) << Log("learner.log");
  std::filesystem::remove(dir_ + "/learner.port");

  const int replay_port = StartReplay(kGame);
  ASSERT_GT(replay_port, 0);
  StartLearner(kGame, replay_port);
  const int learner_port = ReadPort(dir_ + "/learner.port");
  ASSERT_GT(learner_port, 0);
  InsertEpisodes(replay_port, 64);

  auto stub = hanabi_sad::LearnerService::NewStub(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", learner_port), grpc::InsecureChannelCredentials()));
  int64_t version = -1;
  grpc::Status fetched;
  PollUntil(
      absl::Seconds(90),
      [&] {
        grpc::ClientContext context;
        hanabi_sad::GetWeightsRequest request;
        request.set_have_version(version);
        request.set_actor_id("integration-test");
        auto reader = stub->GetWeights(&context, request);
        hanabi_sad::WeightsChunk chunk;
        bool first = true;
        while (reader->Read(&chunk)) {
          if (first) version = chunk.version();
          first = false;
        }
        fetched = reader->Finish();
        // A failed fetch ends the wait (asserted below); versions are update counts.
        return !fetched.ok() || version >= 50;
      },
      absl::Milliseconds(100));
  ASSERT_TRUE(fetched.ok()) << fetched.error_message();
  EXPECT_GE(version, 50) << "the learner published new weights as it trained\n"
                         << Log("learner.log");

  // The learner's status reflects the training.
  {
    grpc::ClientContext context;
    hanabi_sad::GetStatusRequest request;
    request.set_include_actors(true);
    hanabi_sad::GetStatusResponse status;
    ASSERT_TRUE(stub->GetStatus(&context, request, &status).ok());
    EXPECT_GE(status.status().updates(), 10);
    EXPECT_GT(status.status().replay_size(), 0);
    EXPECT_GE(status.status().actors_size(), 1) << "the test asked for weights as an actor";
  }
  // The new priorities came back to the replay server.
  {
    auto replay = hanabi_sad::ReplayService::NewStub(grpc::CreateChannel(
        absl::StrCat("127.0.0.1:", replay_port), grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse stats;
    ASSERT_TRUE(replay->GetStats(&context, {}, &stats).ok());
    EXPECT_GT(stats.stats().priority_updates(), 0);
    EXPECT_GT(stats.stats().sampled(), 0);
  }
  learner_->Signal(SIGTERM);
  EXPECT_EQ(*learner_->Wait(absl::Seconds(30)), 0) << Log("learner.log");
  replay_->Signal(SIGTERM);
  EXPECT_EQ(*replay_->Wait(absl::Seconds(30)), 0) << Log("replay.log");
  EXPECT_NE(Log("learner.log").find("learner stopped after"), std::string::npos);
  // A final checkpoint was written; a restarted learner resumes from it.
  EXPECT_FALSE(std::filesystem::is_empty(dir_ + "/checkpoints"));
  std::filesystem::remove(dir_ + "/learner.port");
  StartLearner(kGame, /*replay_port=*/1);
  ASSERT_GT(ReadPort(dir_ + "/learner.port"), 0);
  EXPECT_NE(Log("learner.log").find("resumed from"), std::string::npos) << Log("learner.log");
  learner_->Signal(SIGTERM);
  EXPECT_EQ(*learner_->Wait(absl::Seconds(30)), 0);
}

// Before the replay holds replay.min_size_to_sample episodes there is nothing to train on: the
// learner says how far the warm-up is, and its status gives the replay's size.
TEST_F(Services, ALearnerReportsTheWarmUp) {
  const int replay_port = StartReplay(kGame);
  ASSERT_GT(replay_port, 0);
  InsertEpisodes(replay_port, 8);  // of the 16 sampling waits for
  // A second --set adds to the first (before, it replaced it: the learner lost its game and
  // refused the replay).
  StartLearner(kGame, replay_port, "", {"--set", "learner.log_interval_s=1"});
  const int learner_port = ReadPort(dir_ + "/learner.port");
  ASSERT_GT(learner_port, 0);
  auto stub = hanabi_sad::LearnerService::NewStub(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", learner_port), grpc::InsecureChannelCredentials()));
  const std::string line = "waiting for the replay to fill: 8 of 16 episodes";
  int64_t replay_size = 0;
  PollUntil(
      absl::Seconds(30),
      [&] {
        grpc::ClientContext context;
        hanabi_sad::GetStatusResponse status;
        if (stub->GetStatus(&context, {}, &status).ok()) {
          replay_size = status.status().replay_size();
        }
        return replay_size == 8 && Log("learner.log").find(line) != std::string::npos;
      },
      absl::Milliseconds(200));
  EXPECT_EQ(replay_size, 8);
  EXPECT_NE(Log("learner.log").find(line), std::string::npos) << Log("learner.log");
  learner_->Signal(SIGTERM);
  EXPECT_EQ(*learner_->Wait(absl::Seconds(30)), 0) << Log("learner.log");
  replay_->Signal(SIGTERM);
  EXPECT_EQ(*replay_->Wait(absl::Seconds(30)), 0);
}

// A replay server that vanished without closing its connections (frozen with SIGSTOP: its
// sockets stay open and answer nothing, as a machine cut off does) does not hold the learner's
// stop: its final checkpoint is written within seconds of SIGTERM and it exits well within
// the grace period the manifests give it (2 minutes).
TEST_F(Services, ALearnerStopsInTimeWhenItsReplayVanished) {
  const int replay_port = StartReplay(kGame);
  ASSERT_GT(replay_port, 0);
  InsertEpisodes(replay_port, 64);
  StartLearner(kGame, replay_port, ",learner.log_interval_s=1");
  ASSERT_GT(ReadPort(dir_ + "/learner.port"), 0);
  PollUntil(
      absl::Seconds(60), [&] { return Log("learner.log").find("learner: ") != std::string::npos; },
      absl::Milliseconds(100));
  ASSERT_NE(Log("learner.log").find("learner: "), std::string::npos) << Log("learner.log");
  replay_->Signal(SIGSTOP);
  absl::SleepFor(absl::Seconds(2));  // priority updates now wait on the frozen replay
  const absl::Time stop = absl::Now();
  learner_->Signal(SIGTERM);
  auto code = learner_->Wait(absl::Seconds(60));
  const absl::Duration took = absl::Now() - stop;
  replay_->Signal(SIGCONT);
  ASSERT_TRUE(code.ok()) << "the learner did not stop within 60 s: " << Log("learner.log");
  EXPECT_EQ(*code, 0) << Log("learner.log");
  // The update in flight, the checkpoint, and 5 s at most for the priorities still queued.
  EXPECT_LT(took, absl::Seconds(15)) << Log("learner.log");
  EXPECT_NE(Log("learner.log").find("learner stopped after"), std::string::npos);
  EXPECT_FALSE(std::filesystem::is_empty(dir_ + "/checkpoints"));
  std::printf("stopped in %.1f s with the replay frozen\n", absl::ToDoubleSeconds(took));
  replay_->Signal(SIGTERM);
  EXPECT_EQ(*replay_->Wait(absl::Seconds(30)), 0);
}

// learner.checkpoint_interval_s: a learner killed with SIGKILL (no final checkpoint) before it
// reached checkpoint_interval updates still leaves checkpoints, one a second here.
TEST_F(Services, ALearnerCheckpointsOnATimeIntervalToo) {
  const int replay_port = StartReplay(kGame);
  ASSERT_GT(replay_port, 0);
  StartLearner(kGame, replay_port,
               ",learner.checkpoint_interval=1000000,learner.checkpoint_interval_s=1");
  ASSERT_GT(ReadPort(dir_ + "/learner.port"), 0);
  InsertEpisodes(replay_port, 64);
  int checkpoints = 0;
  PollUntil(
      absl::Seconds(60),
      [&] {
        const std::string log = Log("learner.log");
        checkpoints = 0;
        for (size_t at = log.find("checkpoint at update"); at != std::string::npos;
             at = log.find("checkpoint at update", at + 1)) {
          ++checkpoints;
        }
        return checkpoints >= 2;
      },
      absl::Milliseconds(200));
  EXPECT_GE(checkpoints, 2) << Log("learner.log");
  learner_->Signal(SIGKILL);
  (void)learner_->Wait(absl::Seconds(10));
  learner_.reset();
  EXPECT_FALSE(std::filesystem::is_empty(dir_ + "/checkpoints"));
  // The next learner resumes from one of them.
  std::filesystem::remove(dir_ + "/learner.port");
  StartLearner(kGame, replay_port);
  ASSERT_GT(ReadPort(dir_ + "/learner.port"), 0);
  EXPECT_NE(Log("learner.log").find("resumed from"), std::string::npos) << Log("learner.log");
  learner_->Signal(SIGTERM);
  EXPECT_EQ(*learner_->Wait(absl::Seconds(30)), 0);
  replay_->Signal(SIGTERM);
  EXPECT_EQ(*replay_->Wait(absl::Seconds(30)), 0);
}

// A run that diverges (plain SGD at a learning rate far too high, unclipped) stops by itself,
// naming why, and what it published and checkpointed on the way is finite: a learner started
// again resumes from its checkpoint.
TEST_F(Services, ADivergingLearnerStopsNamingItAndKeepsOnlyFiniteWeights) {
  const int replay_port = StartReplay(kGame);
  ASSERT_GT(replay_port, 0);
  InsertEpisodes(replay_port, 64);
  const std::string diverging =
      ",learner.optimizer=SGD,learner.td_loss=SQUARED,learner.learning_rate=10,"
      "learner.max_grad_norm=1e30,learner.max_nonfinite_steps=5,learner.publish_interval=1,"
      "learner.checkpoint_interval=1";
  StartLearner(kGame, replay_port, diverging);
  auto code = learner_->Wait(absl::Seconds(120));
  ASSERT_TRUE(code.ok()) << code.status() << "\n" << Log("learner.log");
  EXPECT_EQ(*code, 1) << Log("learner.log");
  const std::string log = Log("learner.log");
  EXPECT_NE(log.find("skipped a training step whose loss"), std::string::npos) << log;
  EXPECT_NE(log.find("training has diverged: 5 steps in a row"), std::string::npos) << log;
  std::filesystem::remove(dir_ + "/learner.port");
  StartLearner(kGame, /*replay_port=*/1, diverging);
  ASSERT_GT(ReadPort(dir_ + "/learner.port"), 0);
  EXPECT_NE(Log("learner.log").find("resumed from"), std::string::npos) << Log("learner.log");
  learner_->Signal(SIGTERM);
  EXPECT_EQ(*learner_->Wait(absl::Seconds(30)), 0);
  replay_->Signal(SIGTERM);
  EXPECT_EQ(*replay_->Wait(absl::Seconds(30)), 0);
}

// A checkpoint that cannot be written (here its directory is a link to /proc, which lists but
// takes no file, as a full or read-only volume refuses one) is an alarm: training goes on, the
// status says so, and the checkpoint is tried again until it succeeds. Failing for longer than
// learner.checkpoint_failure_timeout_s ends the learner, naming the error.
TEST_F(Services, AFailedCheckpointIsAnAlarmNotTheEndOfTraining) {
  const int replay_port = StartReplay(kGame);
  ASSERT_GT(replay_port, 0);
  InsertEpisodes(replay_port, 64);
  const std::string link = dir_ + "/checkpoints_link";
  auto point_at = [&](const std::string& target) {
    std::filesystem::remove(link + ".new");
    std::filesystem::create_directory_symlink(target, link + ".new");
    std::filesystem::rename(link + ".new", link);  // atomic: the learner sees one or the other
  };
  point_at("/proc");
  const std::string every = absl::StrCat(",learner.checkpoint_dir=", link,
                                         ",learner.checkpoint_interval=20,"
                                         "learner.checkpoint_interval_s=1");
  StartLearner(kGame, replay_port, every);
  const int learner_port = ReadPort(dir_ + "/learner.port");
  ASSERT_GT(learner_port, 0);
  auto stub = hanabi_sad::LearnerService::NewStub(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", learner_port), grpc::InsecureChannelCredentials()));
  auto status = [&] {
    grpc::ClientContext context;
    hanabi_sad::GetStatusResponse response;
    EXPECT_TRUE(stub->GetStatus(&context, {}, &response).ok());
    return response.status();
  };
  hanabi_sad::LearnerStatus failing;
  PollUntil(
      absl::Seconds(60),
      [&] {
        failing = status();
        return failing.checkpoints_failed() >= 2;
      },
      absl::Milliseconds(100));
  ASSERT_GE(failing.checkpoints_failed(), 2) << Log("learner.log");
  EXPECT_GT(failing.checkpoint_failing_s(), 0);
  EXPECT_NE(failing.last_checkpoint_error().find("checkpoint-"), std::string::npos)
      << failing.last_checkpoint_error();
  EXPECT_NE(Log("learner.log").find("checkpoint failed ("), std::string::npos);
  // Training went on meanwhile.
  PollUntil(
      absl::Seconds(30), [&] { return status().updates() > failing.updates() + 20; },
      absl::Milliseconds(100));
  EXPECT_GT(status().updates(), failing.updates() + 20);
  // The volume mended: the next try writes it, and the alarm is over.
  std::filesystem::create_directories(dir_ + "/checkpoints_mended");
  point_at(dir_ + "/checkpoints_mended");
  hanabi_sad::LearnerStatus mended;
  PollUntil(
      absl::Seconds(30),
      [&] {
        mended = status();
        return mended.checkpoint_failing_s() == 0;
      },
      absl::Milliseconds(100));
  EXPECT_EQ(mended.checkpoint_failing_s(), 0) << Log("learner.log");
  EXPECT_TRUE(mended.last_checkpoint_error().empty());
  EXPECT_FALSE(std::filesystem::is_empty(dir_ + "/checkpoints_mended"));
  EXPECT_NE(Log("learner.log").find("checkpoints are written again"), std::string::npos);
  learner_->Signal(SIGTERM);
  EXPECT_EQ(*learner_->Wait(absl::Seconds(30)), 0) << Log("learner.log");

  // Failing for longer than the timeout ends the learner, naming why.
  std::filesystem::remove(dir_ + "/learner.port");
  point_at("/proc");
  StartLearner(kGame, replay_port, every + ",learner.checkpoint_failure_timeout_s=2");
  auto code = learner_->Wait(absl::Seconds(60));
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 1);
  EXPECT_NE(Log("learner.log").find("checkpoints have failed for"), std::string::npos)
      << Log("learner.log");

  // A checkpoint directory that cannot even be listed is not taken for an empty one: a fresh
  // start would train over a run whose checkpoints it cannot see.
  std::ofstream(dir_ + "/not_a_directory") << "x";
  point_at(dir_ + "/not_a_directory");
  StartLearner(kGame, replay_port, every);
  code = learner_->Wait(absl::Seconds(60));
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 1);
  EXPECT_NE(Log("learner.log").find("cannot list the directory"), std::string::npos)
      << Log("learner.log");
  replay_->Signal(SIGTERM);
  EXPECT_EQ(*replay_->Wait(absl::Seconds(30)), 0);
}

TEST_F(Services, ALearnerForAnotherGameRefusesTheReplayServer) {
  const int replay_port = StartReplay(kGame);
  ASSERT_GT(replay_port, 0);
  StartLearner("game.preset=Hanabi-Small", replay_port);
  auto code = learner_->Wait(absl::Seconds(60));
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 1);
  EXPECT_NE(Log("learner.log").find("serves another game"), std::string::npos)
      << Log("learner.log");
  replay_->Signal(SIGTERM);
  EXPECT_EQ(*replay_->Wait(absl::Seconds(30)), 0);
}

}  // namespace
}  // namespace hanabi
