#include "learner/evaluate_tool.h"

#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/model/net_options.h"
#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "learner/checkpoints.h"
#include "learner/cross_play.h"
#include "learner/trainer.h"

namespace hanabi::learner {
namespace {

using ::testing::HasSubstr;

hanabi_sad::RunConfig Config(const std::vector<std::string>& extra) {
  std::vector<std::string> o = {"game.preset=Hanabi-Very-Small", "model.hidden_size=16",
                                "model.lstm_layers=1", "replay.capacity=100",
                                "replay.min_size_to_sample=1"};
  o.insert(o.end(), extra.begin(), extra.end());
  return *ResolveRunConfig("", o);
}

class EvaluateToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/evaluate_tool_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
  }
  // A checkpoint of a fresh trainer for `config`, in its own directory; its path.
  std::string CheckpointOf(const hanabi_sad::RunConfig& config, const std::string& name) {
    const std::string dir = dir_ + "/" + name;
    auto trainer = Trainer::Create(config);
    EXPECT_TRUE(trainer.ok()) << trainer.status();
    EXPECT_TRUE(WriteCheckpoint(dir, 1, Trainer::Fingerprint(config), trainer->get()).ok());
    return dir;
  }
  std::string dir_;
};

TEST_F(EvaluateToolTest, ReadsOneCheckpointForAllSeatsOrOnePerSeat) {
  const std::string a = CheckpointOf(Config({}), "a");
  const std::string b = CheckpointOf(Config({"learner.seed=7"}), "b");
  auto one = AgentsFromCheckpoints({a});
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(one->seats.size(), 1u);
  EXPECT_THAT(one->source, HasSubstr("(update 0)"));
  auto two = AgentsFromCheckpoints({a, b});
  ASSERT_TRUE(two.ok()) << two.status();
  EXPECT_EQ(two->seats.size(), 2u);
}

TEST_F(EvaluateToolTest, RefusesSeatsOfAnotherGameOrTheWrongNumberOfThem) {
  const std::string a = CheckpointOf(Config({}), "a");
  const std::string other = CheckpointOf(Config({"game.players=3"}), "other");
  auto mixed = AgentsFromCheckpoints({a, other});
  EXPECT_EQ(mixed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(mixed.status().message(), HasSubstr("plays another game"));
  auto three = AgentsFromCheckpoints({a, a, a});
  EXPECT_EQ(three.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(three.status().message(), HasSubstr("3 checkpoints for 2 seats"));
  EXPECT_FALSE(AgentsFromCheckpoints({dir_ + "/missing"}).ok());
}

TEST_F(EvaluateToolTest, ExportsTheFirstGamesAsHanabLiveReplays) {
  // hanab.live has variants of 3 to 6 colours (Hanabi-Very-Small has 1, Hanabi-Small 2).
  const hanabi_sad::RunConfig config = Config({"game.preset=Hanabi-Full"});
  auto exporter = GameExporter::Create(config.game(), dir_ + "/games", 2);
  ASSERT_TRUE(exporter.ok()) << exporter.status();
  EvaluationOptions options;
  options.num_games = 5;
  options.parallel_games = 3;
  (*exporter)->Attach(&options);
  torch::manual_seed(3);
  R2d2Net net = *CreateR2d2Net(*NetOptionsFor(config));
  auto result = EvaluateGreedy(config.game(), {net}, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE((*exporter)->status().ok()) << (*exporter)->status();
  EXPECT_EQ((*exporter)->exported(), 2);
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/games/game-0.json"));
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/games/game-1.json"));
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/games/game-2.json"));

  const absl::Status small = GameExporter::Create(Config({}).game(), dir_ + "/s", 1).status();
  EXPECT_EQ(small.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(small.message(), HasSubstr("no variant with 1 colors"));
  auto matrix = ResolveRunConfig("", {"game.kind=MATRIX"});
  ASSERT_TRUE(matrix.ok()) << matrix.status();
  EXPECT_EQ(GameExporter::Create(matrix->game(), dir_ + "/m", 1).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(EvaluateToolTest, RunsTheWholeCommandOrNamesTheWrongFlag) {
  EvaluateToolOptions options;
  options.checkpoints = {CheckpointOf(Config({"game.preset=Hanabi-Full"}), "a")};
  options.evaluation.num_games = 4;
  options.evaluation.parallel_games = 2;
  options.export_dir = dir_ + "/games";
  options.export_games = 1;
  auto report = RunEvaluateTool(options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_THAT(*report, HasSubstr("exported 1 games to " + options.export_dir));
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/games/game-0.json"));

  EvaluateToolOptions both = options;
  both.learner = "127.0.0.1:1";
  EXPECT_EQ(RunEvaluateTool(both).status().code(), absl::StatusCode::kInvalidArgument);
  EvaluateToolOptions no_games = options;
  no_games.evaluation.num_games = 0;
  EXPECT_THAT(RunEvaluateTool(no_games).status().message(), HasSubstr("--games"));
  EvaluateToolOptions missing = options;
  missing.checkpoints = {dir_ + "/missing"};
  EXPECT_FALSE(RunEvaluateTool(missing).ok());
}

TEST_F(EvaluateToolTest, WritesEveryGameAsAJsonLineInGameOrder) {
  EvaluateToolOptions options;
  options.checkpoints = {CheckpointOf(Config({}), "a")};
  options.evaluation.num_games = 7;
  options.evaluation.parallel_games = 3;
  options.evaluation.seed = 40;
  options.games_json = dir_ + "/games.jsonl";
  options.action_matrix = dir_ + "/actions.png";
  auto report = RunEvaluateTool(options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_TRUE(std::filesystem::file_size(options.action_matrix) > 1000);
  std::ifstream in(options.games_json);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    EXPECT_THAT(line, HasSubstr(absl::StrCat("{\"game\": ", n, ", \"seed\": ", 40 + n, ",")));
    EXPECT_THAT(line, HasSubstr("\"moves\": ["));
    ++n;
  }
  EXPECT_EQ(n, 7);
}

// Three agents (two the same): a 3 x 3 table whose identical agents' cells agree, with the
// text, the JSON and the picture.
TEST_F(EvaluateToolTest, PlaysEveryOrderedPairForTheCrossPlayTable) {
  const hanabi_sad::RunConfig config = Config({"game.preset=Hanabi-Small"});
  const std::string a = CheckpointOf(config, "a");
  const std::string b = CheckpointOf(Config({"game.preset=Hanabi-Small", "learner.seed=9"}), "b");
  EvaluateToolOptions options;
  options.cross_play = {a, b, a};
  options.evaluation.num_games = 20;
  options.evaluation.parallel_games = 10;
  options.jobs = 2;
  options.cross_play_json = dir_ + "/table.json";
  options.cross_play_png = dir_ + "/table.png";
  auto report = RunEvaluateTool(options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_THAT(*report, HasSubstr("name       M0     M1     M2    mean"));
  EXPECT_THAT(*report, HasSubstr("M2 = " + a));
  EXPECT_THAT(*report, HasSubstr("180 games in"));
  EXPECT_TRUE(std::filesystem::file_size(options.cross_play_png) > 1000);
  std::ifstream in(options.cross_play_json);
  const std::string json((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_THAT(json, HasSubstr("\"games_per_cell\": 20"));
  EXPECT_THAT(json, HasSubstr("\"sem\": [["));

  auto table = PlayCrossPlay({a, b, a}, options.evaluation, 1);
  ASSERT_TRUE(table.ok()) << table.status();
  for (int j = 0; j < 3; ++j) {  // M0 and M2 are one agent: rows 0 and 2 agree, as do columns
    EXPECT_EQ(table->cells[0][j].mean_score, table->cells[2][j].mean_score);
    EXPECT_EQ(table->cells[j][0].mean_score, table->cells[j][2].mean_score);
  }

  EvaluateToolOptions one = options;
  one.cross_play = {a};
  EXPECT_THAT(RunEvaluateTool(one).status().message(), HasSubstr("2 or more"));
  EvaluateToolOptions other = options;
  other.cross_play = {a, CheckpointOf(Config({"game.players=3"}), "three")};
  EXPECT_EQ(RunEvaluateTool(other).status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(ActionMatrixTest, CountsEachMoveAfterThePartnersPrevious) {
  const hanabi_sad::RunConfig config = Config({"game.preset=Hanabi-Full"});
  // Move ids of 2-player Hanabi-Full: 5 = play slot 1, 10 = hint R, 15 = hint 1, 0 = discard 1.
  std::vector<GameRecord> games = {{0, 1, 0, {10, 5, 10, 5, 15}}, {1, 2, 0, {10, 0}}};
  const ActionMatrix m = ConditionalActions(games, config.game(), 21);
  ASSERT_EQ(m.labels.size(), 21u);
  EXPECT_EQ(m.labels[0], "discard 1");
  EXPECT_EQ(m.labels[5], "play 1");
  EXPECT_EQ(m.labels[10], "hint R");
  EXPECT_EQ(m.labels[15], "hint 1");
  EXPECT_EQ(m.labels[20], "no-op");
  EXPECT_EQ(m.row_counts[10], 3);  // after hint R: play 1, play 1, discard 1
  EXPECT_DOUBLE_EQ(m.share[10][5], 2.0 / 3);
  EXPECT_DOUBLE_EQ(m.share[10][0], 1.0 / 3);
  EXPECT_DOUBLE_EQ(m.share[5][10], 0.5);
  EXPECT_DOUBLE_EQ(m.share[5][15], 0.5);
  EXPECT_EQ(m.row_counts[15], 0);
}

TEST(EvaluationReportTest, PrintsTheFiguresTheHistogramAndThePaperRow) {
  Agents agents;
  agents.config = Config({"learner.method=SAD"});
  agents.seats.resize(1, R2d2Net(nullptr));
  agents.source = "ckpt.pt (update 10)";
  EvaluationOptions options;
  options.seed = 4;
  EvaluationResult result;
  result.games = 4;
  result.mean_score = 2.5;
  result.sem = 0.5;
  result.perfect_rate = 0.25;
  result.max_score = 3;
  result.histogram = {0, 1, 1, 2};
  const std::string report = EvaluationReport(agents, options, result);
  EXPECT_THAT(report, HasSubstr("agent: ckpt.pt (update 10)\n"));
  EXPECT_THAT(report,
              HasSubstr("protocol: greedy (epsilon 0), no step cap, as the paper evaluates\n"));
  EXPECT_THAT(
      report,
      HasSubstr("4 games, seed 4: mean score 2.50 +/- 0.50 (s.e.m.), perfect (3) 25.00%\n"));
  // The longest bar is 50 wide; the others in proportion.
  EXPECT_THAT(report, HasSubstr("   3      2 " + std::string(50, '#') + "\n"));
  EXPECT_THAT(report, HasSubstr("   1      1 " + std::string(25, '#') + "\n"));
  EXPECT_THAT(report, HasSubstr("   0      0 \n"));
  EXPECT_THAT(report, HasSubstr("\n| SAD | 2.50 +/- 0.50, 25.00% |  |  |  |\n"));
  options.max_steps = 80;
  EXPECT_THAT(EvaluationReport(agents, options, result),
              HasSubstr("(2 | 3 | 4 | 5 players; cut off after 80 moves, scored 0)"));
}

}  // namespace
}  // namespace hanabi::learner
