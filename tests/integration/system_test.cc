// The whole system as separate processes on 127.0.0.1 (ports picked at run time): the real
// replay_server, learner and actor executables.
//   1. The matrix game, SAD and IQL: the learner trains to its last update, exits 0 and leaves
//      a checkpoint that evaluates (the score is printed; the 20-seed threshold is the slow
//      test matrix_table_sad_mean, deploy/matrix_table.sh).
//   2. 2-player Hanabi-Very-Small with a small network for a bounded time: episodes flow, the
//      learner trains and publishes, the actor picks up new versions, /status and /metrics
//      answer, the evaluation runs and rises above the untrained score; meanwhile the replay
//      server is killed with SIGKILL and restarted, and the actor resumes by itself without
//      losing an acknowledged episode: each one is in the replay's listing with the content the
//      actor sent (the digests of its audit log).
//   3. The learner restarted from its checkpoint, after SIGTERM and after SIGKILL: the actor
//      acts with the resumed learner's weights (older ones after SIGKILL) within seconds.
// Every process is stopped by the fixture, also when a test fails.
#include <signal.h>

#include <filesystem>
#include <fstream>
#include <optional>
#include <regex>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/model/evaluation.h"
#include "common/model/net_options.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "learner/checkpoints.h"
#include "proto/learner_service.grpc.pb.h"
#include "proto/replay_service.grpc.pb.h"
#include "tests/child_process.h"
#include "tests/integration/system_fixture.h"
#include "tests/poll_until.h"

namespace hanabi {
namespace {

using test_support::PollUntil;

const std::string kConfigs = std::string(HANABI_SOURCE_DIR) + "/deploy/configs/";

class MatrixSystemTest : public SystemTest {
 public:
  double Run(const std::string& config, int seed) {
    const std::string set = absl::StrCat("learner.max_updates=8000,learner.seed=", seed,
                                         ",learner.eval_interval=0,actor.seed=", seed);
    StartReplay(kConfigs + config, set, "127.0.0.1:0");
    StartLearner(kConfigs + config, set);
    StartActor("--actor_id=matrix");
    auto code = learner_->Wait(absl::Seconds(120));  // exits 0 at max_updates
    EXPECT_TRUE(code.ok() && *code == 0) << Log("learner.log");
    StopAll();
    auto policy = learner::ReadCheckpointPolicy(dir_ + "/checkpoints");
    EXPECT_TRUE(policy.ok()) << policy.status();
    if (!policy.ok()) return 0;
    EvaluationOptions options;
    options.num_games = 1000;
    options.seed = 99;
    auto result = EvaluateGreedy(policy->config.game(), {policy->net}, options);
    EXPECT_TRUE(result.ok()) << result.status();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    return result.ok() ? result->mean_score : 0;
  }
};

TEST_F(MatrixSystemTest, SadAndIqlTrainToACheckpointThatEvaluates) {
  // Run() fails the test when the learner does not finish or leaves no checkpoint.
  const double sad = Run("matrix_sad.textproto", 1);
  std::printf("matrix game, three processes, tabular SAD, seed 1: %.3f\n", sad);
  const double iql = Run("matrix_iql.textproto", 1);
  std::printf("matrix game, three processes, tabular IQL (seat sequences), seed 1: %.3f\n", iql);
}

// The run both Hanabi tests below train: Hanabi-Very-Small with a small network.
const char kVerySmallHanabi[] =
    "game.preset=Hanabi-Very-Small,model.hidden_size=64,replay.capacity=262144,"
    "replay.min_size_to_sample=256,replay.samples_per_insert=0,replay.stats_log_interval_s=2,"
    "learner.batch_size=32,learner.learning_rate=1e-3,learner.target_sync_interval=100,"
    "learner.eval_interval=100,learner.eval_games=300,learner.log_interval_s=5,actor.log_"
    "interval_s=2";

// A learning threshold under a wall-clock limit: registered as its own test, labelled slow
// (tests/CMakeLists.txt).
TEST_F(SystemTest, HanabiLearnsToBeatAnUntrainedNetwork) {
  const std::string config = kConfigs + "sad_2p_cpu.textproto";
  // The untrained score: a fresh network of the same shape.
  auto run_config = ResolveRunConfig(config, absl::StrSplit(kVerySmallHanabi, ','));
  ASSERT_TRUE(run_config.ok()) << run_config.status();
  EvaluationOptions eval;
  eval.num_games = 300;
  eval.seed = static_cast<uint32_t>(run_config->learner().eval_seed());
  torch::manual_seed(7);
  const double untrained =
      EvaluateGreedy(run_config->game(), {R2d2Net(*NetOptionsFor(*run_config))}, eval)->mean_score;
  StartReplay(config, kVerySmallHanabi, "127.0.0.1:0");
  StartLearner(config, kVerySmallHanabi);
  StartActor("--games_per_thread=16");
  // Training goes on until an evaluation beats the untrained score by a margin (the s.e.m.
  // of 300 games is about 0.05 here). Measured on 2 cores: about 0.2 after 800 updates, 0.6
  // after 1,300 (a few minutes).
  constexpr double kMargin = 0.4;
  double best = -1;
  PollUntil(
      absl::Seconds(420),
      [&] {
        const hanabi_sad::LearnerStatus status = LearnerStatus();
        if (status.has_last_evaluation()) {
          best = std::max(best, status.last_evaluation().mean_score());
        }
        return best >= untrained + kMargin;
      },
      absl::Seconds(2));
  std::printf("Hanabi-Very-Small: untrained %.2f, best evaluation %.2f after %lld updates\n",
              untrained, best, static_cast<long long>(LearnerStatus().updates()));
  EXPECT_GE(best, untrained + kMargin) << Log("learner.log");
}

TEST_F(SystemTest, HanabiTrainsThroughAReplayRestartWithoutLosingEpisodes) {
  const std::string config = kConfigs + "sad_2p_cpu.textproto";
  const std::string set =
      absl::StrCat(kVerySmallHanabi, ",actor.acknowledged_log=", dir_, "/acknowledged.log");
  StartReplay(config, set, "127.0.0.1:0");
  StartLearner(config, set);
  StartActor("--games_per_thread=16");
  const int replay_port = replay_port_;

  // Episodes flow and the learner trains.
  PollUntil(
      absl::Seconds(60), [&] { return LearnerStatus().updates() >= 50; }, absl::Milliseconds(500));
  ASSERT_GE(LearnerStatus().updates(), 50) << Log("learner.log") << Log("actor.log");

  // The replay server is killed (no final checkpoint: what it acknowledged comes back from its
  // write-ahead log) and comes back on the same port as soon as it is gone.
  replay_->Signal(SIGKILL);
  ASSERT_EQ(*replay_->Wait(absl::Seconds(60)), 128 + SIGKILL) << Log("replay.log");
  StartReplay(config, set, absl::StrCat("127.0.0.1:", replay_port));
  ASSERT_EQ(replay_port_, replay_port);
  const int64_t restored = ReplayStats().size();
  EXPECT_GT(restored, 0);
  PollUntil(
      absl::Seconds(60), [&] { return ReplayStats().inserted() != 0; }, absl::Milliseconds(500));
  EXPECT_GT(ReplayStats().inserted(), 0) << "the actor did not resume: " << Log("actor.log");

  // Training goes on to the learner's first evaluation (learner.eval_interval updates).
  PollUntil(
      absl::Seconds(300), [&] { return LearnerStatus().has_last_evaluation(); }, absl::Seconds(1));
  ASSERT_TRUE(LearnerStatus().has_last_evaluation()) << Log("learner.log");

  // The actor picked up new weights versions; /status and /metrics answer.
  const hanabi_sad::LearnerStatus status = LearnerStatus();
  EXPECT_GT(status.weights_version(), 5);
  ASSERT_EQ(status.actors_size(), 1);
  // The actor's progress lines name the weights its forward passes use; they change between
  // passes, and acting pauses while the replay is away, so a line with a new version may come
  // a log interval after the restart: waited for.
  const std::regex version_pattern("weights v(\\d+)");
  int64_t newest = -1;
  std::string actor_log;
  PollUntil(
      absl::Seconds(60),
      [&] {
        actor_log = Log("actor.log");
        for (std::sregex_iterator it(actor_log.begin(), actor_log.end(), version_pattern);
             it != std::sregex_iterator(); ++it) {
          newest = std::max<int64_t>(newest, std::stoll((*it)[1]));
        }
        return newest > 0;
      },
      absl::Milliseconds(500));
  EXPECT_GT(newest, 0) << actor_log;
  httplib::Client http("127.0.0.1", http_port_);
  auto json = http.Get("/status");
  ASSERT_TRUE(json && json->status == 200);
  for (const char* field : {"\"updates\"", "\"last_evaluation\"", "\"mean_score\"", "\"actors\"",
                            "\"replay_insert_rate\""}) {
    EXPECT_NE(json->body.find(field), std::string::npos) << field;
  }
  auto metrics = http.Get("/metrics");
  ASSERT_TRUE(metrics && metrics->status == 200);
  EXPECT_NE(metrics->body.find("hanabi_learner_eval_mean_score"), std::string::npos);

  // The actor stops cleanly; every episode it saw acknowledged is in the replay exactly once.
  actor_->Signal(SIGTERM);
  ASSERT_EQ(*actor_->Wait(absl::Seconds(30)), 0) << Log("actor.log");
  std::smatch acked;
  const std::string final_log = Log("actor.log");
  ASSERT_TRUE(std::regex_search(final_log, acked, std::regex("(\\d+) episodes acknowledged")))
      << final_log;
  EXPECT_EQ(ReplayStats().size(), std::stoll(acked[1])) << "acknowledged episodes were lost";

  // The evaluate tool reads the learner's final checkpoint (hanab.live has no one-colour
  // variant, so the export is tested with its unit tests).
  StopAll();
  // And each of them with the content the actor sent: its digest in the actor's audit log is
  // the one the replay's listing gives.
  const std::map<std::string, std::string> listed = ListEpisodes(config, set);
  std::istringstream audit(Log("acknowledged.log"));
  std::string actor_id, incarnation, sequence, digest;
  int64_t audited = 0;
  while (audit >> actor_id >> incarnation >> sequence >> digest) {
    const std::string identity = absl::StrCat(actor_id, " ", incarnation, " ", sequence);
    auto it = listed.find(identity);
    ASSERT_NE(it, listed.end()) << identity << " was acknowledged and is lost";
    EXPECT_EQ(it->second, digest) << identity << " is held with other content";
    ++audited;
  }
  EXPECT_GE(audited, std::stoll(acked[1])) << "the audit log lacks acknowledged episodes";
  auto evaluate = ChildProcess::Start(
      {EVALUATE_BINARY, "--checkpoint=" + dir_ + "/checkpoints", "--games=40", "--parallel=8"},
      dir_ + "/evaluate.log");
  ASSERT_TRUE(evaluate.ok());
  ASSERT_EQ(*evaluate->Wait(absl::Seconds(120)), 0) << Log("evaluate.log");
  const std::string report = Log("evaluate.log");
  EXPECT_NE(report.find("40 games, seed 1: mean score"), std::string::npos) << report;
  EXPECT_NE(report.find("paper table row"), std::string::npos) << report;
}

// The learner restarts twice from its checkpoint and the actor must act with the resumed
// learner's weights within seconds each time: after SIGTERM (a final checkpoint at the last
// update), and after SIGKILL, when the newest checkpoint is older than the weights the actor
// holds, so the resumed weights have a lower version than the actor's.
TEST_F(SystemTest, ActorsTakeTheWeightsOfARestartedLearnerWithinSeconds) {
  const std::string config = kConfigs + "sad_2p_cpu.textproto";
  // No periodic checkpoints: the only ones are written at SIGTERM.
  const std::string set =
      "game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=4096,"
      "replay.min_size_to_sample=64,learner.batch_size=16,learner.eval_interval=0,"
      "learner.checkpoint_interval=1000000,learner.publish_interval=2,actor.weights_poll_s=0.5";
  StartReplay(config, set, "127.0.0.1:0");
  StartLearner(config, set);
  StartActor("--games_per_thread=8");
  const int learner_port = learner_port_;

  // Waits until the actor holds weights of the current learner of at least version `min`.
  auto actor_version = [&](int64_t min) {
    hanabi_sad::LearnerStatus status;
    PollUntil(
        absl::Seconds(60),
        [&] {
          status = LearnerStatus();
          return status.actors_size() == 1 && status.actors(0).weights_version() >= min;
        },
        absl::Milliseconds(100));
    return status;
  };
  auto restart = [&](int signal) {
    learner_->Signal(signal);
    (void)learner_->Wait(absl::Seconds(60));
    learner_.reset();
    std::filesystem::remove(dir_ + "/learner.port");
    std::filesystem::remove(dir_ + "/http.port");
    // The same port: the actor knows only that address.
    StartLearner(config, set, learner_port);
    EXPECT_EQ(learner_port_, learner_port);
  };
  auto resumed_at = [&] {
    const std::string log = Log("learner.log");
    int64_t update = -1;
    const std::regex pattern("resumed from .* at update (\\d+)");
    for (std::sregex_iterator it(log.begin(), log.end(), pattern); it != std::sregex_iterator();
         ++it) {
      update = std::stoll((*it)[1]);
    }
    return update;
  };

  hanabi_sad::LearnerStatus first = actor_version(20);
  ASSERT_GE(first.actors(0).weights_version(), 20) << Log("learner.log") << Log("actor.log");

  // 1. SIGTERM: the learner checkpoints at its last update and resumes there.
  restart(SIGTERM);
  absl::Time restarted = absl::Now();
  const int64_t checkpoint = resumed_at();
  ASSERT_GE(checkpoint, 20) << Log("learner.log");
  hanabi_sad::LearnerStatus second = actor_version(checkpoint);
  const double after_sigterm = absl::ToDoubleSeconds(absl::Now() - restarted);
  ASSERT_GE(second.actors(0).weights_version(), checkpoint) << Log("actor.log");
  EXPECT_NE(second.incarnation(), first.incarnation());

  // 2. The actor moves past the checkpoint; SIGKILL; the learner resumes from the older
  // checkpoint, whose version is lower than the actor's.
  const int64_t held = actor_version(checkpoint + 20).actors(0).weights_version();
  ASSERT_GE(held, checkpoint + 20) << Log("actor.log");
  restart(SIGKILL);
  restarted = absl::Now();
  ASSERT_EQ(resumed_at(), checkpoint) << Log("learner.log");
  hanabi_sad::LearnerStatus third = actor_version(checkpoint);
  const double after_sigkill = absl::ToDoubleSeconds(absl::Now() - restarted);
  ASSERT_GE(third.actors(0).weights_version(), checkpoint)
      << "the actor still acts with the killed learner's weights: " << Log("actor.log");
  EXPECT_NE(third.incarnation(), second.incarnation());
  EXPECT_LT(after_sigterm, 10);
  EXPECT_LT(after_sigkill, 10);
  EXPECT_NE(Log("actor.log").find("from a restarted learner"), std::string::npos);
  std::printf(
      "SIGTERM: resumed at update %lld, the actor acted with its weights %.1f s after the "
      "restart; SIGKILL: the actor held v%lld, the learner resumed at v%lld, the actor acted "
      "with v%lld %.1f s after the restart\n",
      static_cast<long long>(checkpoint), after_sigterm, static_cast<long long>(held),
      static_cast<long long>(checkpoint), static_cast<long long>(third.actors(0).weights_version()),
      after_sigkill);
}

}  // namespace
}  // namespace hanabi
