#include "play/play_game.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "common/model/evaluation.h"
#include "common/model/net_options.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "play/game_view.h"
#include "play/play_server.h"

namespace hanabi::play {
namespace {

using ::testing::HasSubstr;

hanabi_sad::RunConfig SmallAgentConfig(int players) {
  hanabi_sad::RunConfig config;
  config.mutable_game()->set_players(players);
  config.mutable_model()->set_hidden_size(32);
  return config;
}

// A network with fixed random weights: it plays badly, but always the same way.
R2d2Net SmallAgent(const hanabi_sad::RunConfig& config) {
  torch::manual_seed(11);
  R2d2Net net = *CreateR2d2Net(*NetOptionsFor(config));
  net->eval();
  return net;
}

PlayGameOptions Options(int players, int human_seat, uint32_t seed) {
  const hanabi_sad::RunConfig config = SmallAgentConfig(players);
  PlayGameOptions options;
  options.game = config.game();
  options.agent = SmallAgent(config);
  options.agent_name = "test agent";
  options.human_seat = human_seat;
  options.seed = seed;
  return options;
}

// The person's move: the first legal play, else the first legal move (games end fast).
int FirstPlayOrAny(const PlayGame& game) {
  const std::vector<WeighedMove> legal = game.LegalMoves();
  for (const WeighedMove& m : legal) {
    if (game.env().game().GetMove(m.uid).type == MoveType::kPlay) return m.uid;
  }
  return legal.front().uid;
}

TEST(PlayGameTest, DealsAndPlaysTheAgentAsEvaluateDoes) {
  // evaluate's game for seed 5 with the agent in both seats...
  PlayGameOptions options = Options(2, 0, 5);
  std::vector<hanabi::GameRecord> evaluated;
  EvaluationOptions evaluation;
  evaluation.num_games = 1;
  evaluation.seed = 5;
  evaluation.games = &evaluated;
  ASSERT_TRUE(EvaluateGreedy(options.game, {options.agent}, evaluation).ok());
  ASSERT_EQ(evaluated.size(), 1u);
  PlayRecord record;
  record.game = options.game;
  record.seed = 5;
  record.moves = evaluated[0].moves;
  record.score = evaluated[0].score;
  record.finished = true;
  // ...replays to its score from the same seed, and the agent in seat 1 makes the same moves
  // when the person in seat 0 makes the moves evaluate's agent made.
  auto outcome = Replay(record);
  ASSERT_TRUE(outcome.ok()) << outcome.status();
  EXPECT_EQ(outcome->score, evaluated[0].score);
  auto resumed = PlayGame::Resume(options, record);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_TRUE((*resumed)->finished());
  EXPECT_EQ((*resumed)->env().Score(), evaluated[0].score);
  EXPECT_EQ((*resumed)->Record().moves, evaluated[0].moves);
}

TEST(PlayGameTest, ResumeRefusesARecordTheAgentWouldNotHavePlayed) {
  PlayGameOptions options = Options(2, 1, 3);  // the agent moves first
  auto game = PlayGame::Create(options);
  ASSERT_TRUE(game.ok()) << game.status();
  PlayRecord record = (*game)->Record();
  ASSERT_EQ(record.moves.size(), 1u);
  // Another legal first move (the same deal with the person first lists them).
  auto first = PlayGame::Create(Options(2, 0, 3));
  ASSERT_TRUE(first.ok()) << first.status();
  for (const WeighedMove& m : (*first)->LegalMoves()) {
    if (m.uid != record.moves[0]) {
      record.moves[0] = m.uid;
      break;
    }
  }
  auto resumed = PlayGame::Resume(options, record);
  EXPECT_EQ(resumed.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(resumed.status().message(), HasSubstr("other weights"));
}

TEST(PlayGameTest, RefusesAnIllegalMoveAndChangesNothing) {
  auto game = PlayGame::Create(Options(2, 0, 9));
  ASSERT_TRUE(game.ok()) << game.status();
  const std::string before = GameViewJson(**game, "g", nullptr);
  // Every clue token is in hand at the start: no discard.
  const int discard = (*game)->env().game().MoveUid({MoveType::kDiscard, 0, -1, -1, -1});
  absl::Status s = (*game)->HumanMove(discard);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("clue tokens"));
  EXPECT_EQ((*game)->HumanMove(999).code(), absl::StatusCode::kInvalidArgument);
  // A hint that points at no card of the partner's (each colour or rank the hand lacks).
  int pointless = -1;
  for (int uid = 0; uid < (*game)->env().NoOpAction() && pointless < 0; ++uid) {
    const Move& move = (*game)->env().game().GetMove(uid);
    if (move.type != MoveType::kPlay && move.type != MoveType::kDiscard &&
        !(((*game)->env().LegalActions(0) >> uid) & 1)) {
      pointless = uid;
    }
  }
  ASSERT_GE(pointless, 0) << "the deal holds every colour and rank";
  s = (*game)->HumanMove(pointless);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("(no card) is not allowed: a hint must point at one card"));
  EXPECT_EQ(GameViewJson(**game, "g", nullptr), before);
}

TEST(PlayGameTest, TheViewNeverHoldsThePersonsOwnCards) {
  auto game = PlayGame::Create(Options(3, 1, 4));
  ASSERT_TRUE(game.ok()) << game.status();
  for (int move = 0; move < 6 && !(*game)->finished(); ++move) {
    const auto view = nlohmann::json::parse(GameViewJson(**game, "g", nullptr));
    ASSERT_EQ(view["you"], 1);
    for (const auto& hand : view["hands"]) {
      for (const auto& card : hand["cards"]) {
        EXPECT_EQ(card["card"].is_null(), hand["player"] == 1) << card;
      }
    }
    ASSERT_TRUE((*game)->HumanMove(FirstPlayOrAny(**game)).ok());
  }
}

TEST(PlayGameTest, AgentsMoveUntilThePersonsTurnEachWithItsTopThreeMoves) {
  auto game = PlayGame::Create(Options(4, 2, 8));  // agents in seats 0 and 1 move first
  ASSERT_TRUE(game.ok()) << game.status();
  ASSERT_EQ((*game)->moves().size(), 2u);
  for (const PlayedMove& move : (*game)->moves()) {
    ASSERT_EQ(move.considered.size(), 3u);
    EXPECT_EQ(move.considered[0].uid, move.uid);
    EXPECT_GE(move.considered[0].q, move.considered[1].q);
    EXPECT_GE(move.considered[1].q, move.considered[2].q);
    EXPECT_THAT(move.text, HasSubstr(absl::StrCat("Agent ", move.player)));
  }
  EXPECT_TRUE((*game)->your_turn());
  EXPECT_FALSE((*game)->LegalMoves().empty());
}

TEST(PlayGameTest, MovesInWords) {
  auto game = PlayGame::Create(Options(2, 0, 2));
  ASSERT_TRUE(game.ok()) << game.status();
  const State& state = (*game)->env().state();
  const int hint = (*game)->LegalMoves().back().uid;  // a rank hint to the agent
  const Move& move = state.game().GetMove(hint);
  ASSERT_EQ(move.type, MoveType::kRevealRank);
  EXPECT_THAT(MoveIntentText(state, hint, (*game)->names()),
              HasSubstr(absl::StrCat("Tell Agent 1: ", move.rank + 1, "s (card")));
  ASSERT_TRUE((*game)->HumanMove(hint).ok());
  EXPECT_THAT((*game)->moves()[0].text, HasSubstr("You told Agent 1: card"));
}

TEST(PlayRecordTest, RoundTripsThroughJsonAndRefusesMalformedRecords) {
  PlayRecord record;
  record.game = SmallAgentConfig(3).game();
  record.seed = 77;
  record.moves = {1, 2, 3};
  record.score = 4;
  record.names = {"A", "B", "C"};
  auto back = PlayRecord::FromJson(record.ToJson());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->seed, 77u);
  EXPECT_EQ(back->moves, record.moves);
  EXPECT_EQ(back->game.players(), 3);
  EXPECT_EQ(back->names, record.names);
  EXPECT_EQ(PlayRecord::FromJson("[1]").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PlayRecord::FromJson("{\"seed\": 1}").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PlayRecord::FromJson("{\"seed\": 1, \"moves\": [], \"game\": \"players: x\"}")
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

class PlayServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("play_server_test_", ::getpid(), "_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::unique_ptr<PlayServer> Start(uint32_t seed) {
    PlayServerOptions options;
    options.address = "127.0.0.1:0";
    options.games_dir = dir_.string();
    options.game = Options(2, 0, seed);
    auto server = PlayServer::Create(std::move(options));
    EXPECT_TRUE(server.ok()) << server.status();
    return server.ok() ? *std::move(server) : nullptr;
  }

  static nlohmann::json View(PlayServer& server) {
    return nlohmann::json::parse(server.GameView().body);
  }

  // The person's move from the view's legal moves: the first play, else the first.
  static int PlayOrFirst(const nlohmann::json& view) {
    for (const auto& m : view["legal"]) {
      if (m["kind"] == "play") return m["uid"];
    }
    return view["legal"][0]["uid"];
  }

  static std::string MoveBody(int turn, int uid) {
    return absl::StrCat("{\"turn\": ", turn, ", \"uid\": ", uid, "}");
  }

  std::filesystem::path dir_;
};

TEST_F(PlayServerTest, RefusesStaleAndMalformedMovesChangingNothing) {
  auto server = Start(21);
  ASSERT_NE(server, nullptr);
  const nlohmann::json view = View(*server);
  const int turn = view["turn"];
  const int uid = PlayOrFirst(view);
  EXPECT_EQ(server->Move("not json").status, 400);
  EXPECT_EQ(server->Move("{\"uid\": 1}").status, 400);
  EXPECT_EQ(server->Move(MoveBody(turn, 9999)).status, 400);
  EXPECT_EQ(View(*server)["turn"], turn);
  ASSERT_EQ(server->Move(MoveBody(turn, uid)).status, 200);
  const int after = View(*server)["turn"];
  EXPECT_GT(after, turn);
  // A second tab's click on the old page: refused, the game as it was.
  const HttpResponse stale = server->Move(MoveBody(turn, uid));
  EXPECT_EQ(stale.status, 409);
  EXPECT_THAT(stale.body, HasSubstr("moved on"));
  EXPECT_EQ(View(*server)["turn"], after);
}

TEST_F(PlayServerTest, ARestartedServerResumesTheGameInProgress) {
  nlohmann::json before;
  {
    auto server = Start(22);
    ASSERT_NE(server, nullptr);
    nlohmann::json view = View(*server);
    ASSERT_EQ(server->Move(MoveBody(view["turn"], PlayOrFirst(view))).status, 200);
    before = View(*server);
  }
  auto server = Start(50);  // another first seed: the game on disk wins
  ASSERT_NE(server, nullptr);
  const nlohmann::json after = View(*server);
  EXPECT_EQ(after["seed"], 22);
  EXPECT_EQ(after["turn"], before["turn"]);
  EXPECT_EQ(after["hands"], before["hands"]);
  EXPECT_EQ(after["moves"], before["moves"]);
}

TEST_F(PlayServerTest, SavesAFinishedGameThatReplaysToItsScoreAndDealsTheNextSeed) {
  auto server = Start(23);
  ASSERT_NE(server, nullptr);
  nlohmann::json view = View(*server);
  for (int i = 0; i < 200 && !view["finished"].get<bool>(); ++i) {
    ASSERT_EQ(server->Move(MoveBody(view["turn"], PlayOrFirst(view))).status, 200);
    view = View(*server);
  }
  ASSERT_TRUE(view["finished"].get<bool>());
  ASSERT_FALSE(view["saved"].is_null());
  EXPECT_FALSE(std::filesystem::exists(dir_ / "current.json"));
  std::ifstream in(view["saved"]["game"].get<std::string>());
  std::stringstream text;
  text << in.rdbuf();
  auto record = PlayRecord::FromJson(text.str());
  ASSERT_TRUE(record.ok()) << record.status();
  auto outcome = Replay(*record);
  ASSERT_TRUE(outcome.ok()) << outcome.status();
  EXPECT_EQ(outcome->score, view["score"].get<int>());
  int fireworks = 0;
  for (int f : view["fireworks"]) fireworks += f;
  EXPECT_EQ(outcome->fireworks, fireworks);
  hanabi_sad::Episode episode;
  std::ifstream pb(view["saved"]["episode"].get<std::string>(), std::ios::binary);
  ASSERT_TRUE(episode.ParseFromIstream(&pb));
  EXPECT_EQ(episode.num_steps(), view["turn"].get<int>());
  EXPECT_EQ(episode.score(), view["score"].get<int>());
  const auto hanab_live =
      nlohmann::json::parse(std::ifstream(view["saved"]["hanab_live"].get<std::string>()));
  EXPECT_EQ(hanab_live["seed"], "23");
  EXPECT_EQ(hanab_live["actions"].size(), record->moves.size());

  const HttpResponse next = server->NewGame("{}");
  ASSERT_EQ(next.status, 200);
  EXPECT_EQ(nlohmann::json::parse(next.body)["seed"], 24);
  // The same seed twice in a row, both abandoned: each game keeps its own files.
  nlohmann::json first = nlohmann::json::parse(server->NewGame("{\"seed\": 40}").body);
  ASSERT_EQ(server->Move(MoveBody(first["turn"], PlayOrFirst(first))).status, 200);
  nlohmann::json second = nlohmann::json::parse(server->NewGame("{\"seed\": 40}").body);
  ASSERT_EQ(server->Move(MoveBody(second["turn"], PlayOrFirst(second))).status, 200);
  ASSERT_EQ(server->NewGame("{}").status, 200);
  EXPECT_NE(first["game_id"], second["game_id"]);
  EXPECT_TRUE(std::filesystem::exists(dir_ / (first["game_id"].get<std::string>() + ".game.json")));
  EXPECT_TRUE(
      std::filesystem::exists(dir_ / (second["game_id"].get<std::string>() + ".game.json")));
  EXPECT_EQ(server->NewGame("{\"seed\": -3}").status, 400);
  EXPECT_EQ(server->NewGame("[]").status, 400);
}

}  // namespace
}  // namespace hanabi::play
