#include "common/wire/run_config.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "common/hanabi/hanabi_env.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/extreme_values.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(RunConfigTest, DefaultsAreThePapersAndValid) {
  hanabi_sad::RunConfig config;
  EXPECT_TRUE(ValidateRunConfig(config).ok());
  EXPECT_EQ(config.game().players(), 2);
  EXPECT_EQ(config.game().max_episode_length(), 80);
  EXPECT_EQ(config.replay().capacity(), 1 << 17);
  EXPECT_DOUBLE_EQ(config.replay().alpha(), 0.9);
  EXPECT_DOUBLE_EQ(config.replay().beta(), 0.6);
  EXPECT_EQ(config.replay().min_size_to_sample(), 10000);
}

TEST(RunConfigTest, LoadsTextFormatAndReportsSyntaxErrorsWithPosition) {
  auto ok = LoadRunConfig(WriteFile(
      "ok.textproto", "game { players: 3 }\nreplay { capacity: 512 min_size_to_sample: 10 }\n"));
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->game().players(), 3);
  EXPECT_EQ(ok->replay().capacity(), 512);

  auto bad = LoadRunConfig(WriteFile("bad.textproto", "game {\n  playerz: 3\n}\n"));
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(bad.status().message(), HasSubstr("line 2"));
  EXPECT_THAT(bad.status().message(), HasSubstr("playerz"));
  EXPECT_EQ(LoadRunConfig("/no/such/config").status().code(), absl::StatusCode::kNotFound);
}

TEST(RunConfigTest, OverridesSetSingleFields) {
  hanabi_sad::RunConfig config;
  ASSERT_TRUE(ApplyOverride("replay.capacity=4096", &config).ok());
  ASSERT_TRUE(ApplyOverride("game.observation=BELIEF", &config).ok());
  ASSERT_TRUE(ApplyOverride("game.random_start_player=true", &config).ok());
  ASSERT_TRUE(ApplyOverride("replay.alpha=0.5", &config).ok());
  EXPECT_EQ(config.replay().capacity(), 4096);
  EXPECT_EQ(config.game().observation(), hanabi_sad::GameConfig::BELIEF);
  EXPECT_TRUE(config.game().random_start_player());
  EXPECT_DOUBLE_EQ(config.replay().alpha(), 0.5);

  EXPECT_THAT(ApplyOverride("replay.capacityy=1", &config).message(),
              HasSubstr("no field 'replay.capacityy'"));
  EXPECT_THAT(ApplyOverride("replay.capacity=lots", &config).message(),
              HasSubstr("'replay.capacity': 'lots' is not an integer"));
  EXPECT_THAT(ApplyOverride("game.observation=PIXELS", &config).message(), HasSubstr("one of"));
  EXPECT_THAT(ApplyOverride("replay", &config).message(), HasSubstr("field=value"));
  EXPECT_THAT(ApplyOverride("replay=3", &config).message(), HasSubstr("is a message"));
}

TEST(RunConfigTest, ValidationNamesTheField) {
  const std::pair<const char*, const char*> cases[] = {
      {"replay.capacity=0", "'replay.capacity'"},
      {"replay.capacity=100000000000", "'replay.capacity'"},
      {"replay.alpha=1.5", "'replay.alpha'"},
      {"replay.beta=-1", "'replay.beta'"},
      {"replay.min_size_to_sample=200000", "'replay.min_size_to_sample'"},
      {"replay.max_message_bytes=10", "'replay.max_message_bytes'"},
      {"game.max_episode_length=0", "'game.max_episode_length'"},
      {"game.players=7", "'players' is 7"},
      {"game.preset=Hanabi-Tiny", "'game.preset'"},
      {"game.hand_size=9", "'hand_size' is 9"},
      {"learner.batch_size=0", "'learner.batch_size'"},
      {"learner.gamma=2", "'learner.gamma'"},
      {"learner.n_step=0", "'learner.n_step'"},
      {"learner.device=tpu", "'learner.device'"},
      {"learner.learning_rate=0", "'learner.learning_rate'"},
      {"game.observation=BELIEF", "'game.observation' must be SAD for the SAD methods"},
      {"learner.method=VDN", "'game.observation' must not be SAD for VDN"},
      {"learner.optimizer=OPTIMIZER_UNSPECIFIED", "'learner.optimizer'"},
      {"learner.td_loss=TD_LOSS_UNSPECIFIED", "'learner.td_loss'"},
      {"replay.samples_per_insert=-1", "'replay.samples_per_insert'"},
      {"actor.epsilon_anneal_updates=-1", "'actor.epsilon_anneal_updates'"},
      {"model.hidden_size=0", "'model.hidden_size'"},
      {"replay.max_insert_streams=-1", "'replay.max_insert_streams'"},
      {"replay.max_sample_streams=0", "'replay.max_sample_streams'"},
      {"replay.max_bytes=-1", "'replay.max_bytes'"},
      // A lease renewed on its own schedule, but an actor polling less often than its lease
      // lasts would look gone while it holds a slot.
      {"actor.weights_poll_s=30", "'actor.weights_poll_s' must be less than actor.lease_s"},
      {"actor.weights_encoding=int8", "'actor.weights_encoding' 'int8' is none of float32"},
      {"learner.unpacking=later", "'learner.unpacking' 'later' is none of auto, ahead"},
      {"model.fc_layers=3", "'model.fc_layers' must be 1 or 2"},
  };
  for (const auto& [assignment, field] : cases) {
    auto config = ResolveRunConfig("", {assignment});
    EXPECT_EQ(config.status().code(), absl::StatusCode::kInvalidArgument) << assignment;
    EXPECT_THAT(config.status().message(), HasSubstr(field)) << assignment;
  }
  EXPECT_THAT(
      ResolveRunConfig("",
                       {"replay.samples_per_insert=4", "replay.samples_per_insert_tolerance=10"})
          .status()
          .message(),
      HasSubstr("'replay.samples_per_insert_tolerance' must be at least learner.batch_size"));
  // IQL takes the greedy-action input or not (the reference's IQL + SAD).
  EXPECT_TRUE(ResolveRunConfig("", {"learner.method=IQL"}).ok());
  EXPECT_TRUE(ResolveRunConfig("", {"learner.method=IQL", "game.observation=BELIEF"}).ok());
  hanabi_sad::RunConfig matrix;
  matrix.mutable_game()->set_kind(hanabi_sad::GameConfig::MATRIX);
  matrix.mutable_game()->set_players(3);
  EXPECT_THAT(ValidateRunConfig(matrix).message(), HasSubstr("'game.players'"));
}

// Every numeric field at its extremes: refused with an error naming the field (or the field
// it contradicts, by name), or accepted, and then its game can be made and shaped. What an
// accepted value does in the trainer is trainer_test's ExtremeValuesTheValidatorAcceptsTrain.
// Before, learner.learning_rate=1e38 was accepted and ended the learner in an exception.
TEST(RunConfigTest, ExtremeValuesAreRefusedByNameOrRun) {
  int accepted = 0, refused = 0;
  for (const auto& [field, assignment] :
       test_support::ExtremeValues(*hanabi_sad::RunConfig::descriptor())) {
    auto config = ResolveRunConfig("", {assignment});
    if (!config.ok()) {
      ++refused;
      EXPECT_EQ(config.status().code(), absl::StatusCode::kInvalidArgument) << assignment;
      // The field by its path, or (game fields checked as HLE's parameters) by its name.
      const std::string name = field.substr(field.rfind('.') + 1);
      EXPECT_THAT(config.status().message(), HasSubstr(name)) << assignment;
      continue;
    }
    ++accepted;
    auto env = CreateEnvironment(config->game(), 1);
    ASSERT_TRUE(env.ok()) << assignment << ": " << env.status();
    EXPECT_TRUE(SequenceShapeOf(*config).ok()) << assignment;
  }
  std::printf("extreme values: %d accepted, %d refused\n", accepted, refused);
  EXPECT_GT(accepted, 50);
  EXPECT_GT(refused, 200);
  EXPECT_THAT(ResolveRunConfig("", {"learner.learning_rate=1e38"}).status().message(),
              HasSubstr("'learner.learning_rate' must be in (0, 1000]"));
}

TEST(RunConfigTest, ALearnerRefusesAReplayWithOtherCapacityOrLimiterSettings) {
  const auto learner = *ResolveRunConfig("", {"replay.samples_per_insert=1"});
  EXPECT_TRUE(CheckReplayAgreement(learner, learner).ok());
  const auto other = *ResolveRunConfig(
      "", {"replay.capacity=4096", "replay.min_size_to_sample=100", "replay.samples_per_insert=2"});
  const absl::Status s = CheckReplayAgreement(learner, other);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("replay.capacity 4096 (this learner's: 131072)"));
  EXPECT_THAT(s.message(), HasSubstr("replay.min_size_to_sample 100"));
  EXPECT_THAT(s.message(), HasSubstr("replay.samples_per_insert 2 (this learner's: 1)"));
  // A learner's batch that the replay's band cannot hold (a config edited on one side).
  auto big_batch = learner;
  big_batch.mutable_learner()->set_batch_size(1024);
  EXPECT_THAT(CheckReplayAgreement(big_batch, learner).message(),
              HasSubstr("below learner.batch_size + samples_per_insert (1025)"));
  // Settings the learner does not depend on may differ.
  auto checkpoint_elsewhere = learner;
  checkpoint_elsewhere.mutable_replay()->set_checkpoint_path("/elsewhere");
  EXPECT_TRUE(CheckReplayAgreement(learner, checkpoint_elsewhere).ok());
}

TEST(RunConfigTest, RepeatedSetFlagsAddUp) {
  std::vector<std::string> args = {"learner",   "--config=x", "--set=a=1,b=2", "--set",
                                   "c=3",       "-set=d=4",   "-set",          "e=5,,f=6",
                                   "--setx=no", "--",         "--set=g=7"};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  EXPECT_EQ(ConfigOverridesFromArgs(static_cast<int>(argv.size()), argv.data()),
            (std::vector<std::string>{"a=1", "b=2", "c=3", "d=4", "e=5", "f=6"}));
}

TEST(RunConfigTest, ShippedConfigsAreValid) {
  const std::string dir = std::string(HANABI_SOURCE_DIR) + "/deploy/configs";
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    auto config = ResolveRunConfig(entry.path().string(), {});
    ASSERT_TRUE(config.ok()) << entry.path() << ": " << config.status();
    EXPECT_TRUE(ShapeOf(config->game()).ok()) << entry.path();
    ++files;
  }
  EXPECT_GE(files, 21);
}

TEST(RunConfigTest, GamesAreComparedByMeaningNotBytes) {
  auto plain = ResolveRunConfig("", {});
  auto spelled = ResolveRunConfig(
      "", {"game.preset=Hanabi-Full", "game.hand_size=5", "game.max_information_tokens=8",
           "game.players=2", "game.observation=SAD", "game.max_episode_length=80"});
  ASSERT_TRUE(plain.ok() && spelled.ok());
  EXPECT_NE(plain->game().SerializeAsString(), spelled->game().SerializeAsString());
  EXPECT_TRUE(SameGame(plain->game(), spelled->game())) << GameIdentity(spelled->game());
  EXPECT_EQ(GameIdentity(plain->game()),
            "hanabi players 2 colors 5 ranks 5 hand 5 information tokens 8 life tokens 3 start "
            "player 0, observation sad, cut-off 80");
  auto three = ResolveRunConfig("", {"game.players=3"});
  auto belief = ResolveRunConfig("", {"game.observation=BELIEF", "learner.method=VDN"});
  auto small = ResolveRunConfig("", {"game.preset=Hanabi-Small"});
  ASSERT_TRUE(three.ok() && belief.ok() && small.ok());
  EXPECT_FALSE(SameGame(plain->game(), three->game()));
  EXPECT_FALSE(SameGame(plain->game(), belief->game()));
  EXPECT_FALSE(SameGame(plain->game(), small->game()));
  // The matrix game reads only its greedy input.
  auto matrix = ResolveRunConfig("", {"game.kind=MATRIX", "replay.min_size_to_sample=1"});
  auto matrix_players =
      ResolveRunConfig("", {"game.kind=MATRIX", "game.players=2", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(matrix.ok() && matrix_players.ok());
  EXPECT_TRUE(SameGame(matrix->game(), matrix_players->game()));
  EXPECT_FALSE(SameGame(matrix->game(), plain->game()));
}

TEST(RunConfigTest, TheLeverGameAndOtherPlayAreCheckedAndShuffleIsNotPartOfTheGame) {
  auto lever = ResolveRunConfig("", {"game.kind=LEVER", "game.observation=BELIEF",
                                     "learner.method=IQL", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(lever.ok()) << lever.status();
  EXPECT_EQ(GameIdentity(lever->game()), "lever game");
  auto shape = ShapeOf(lever->game());
  ASSERT_TRUE(shape.ok());
  EXPECT_EQ(shape->num_actions, 11);
  EXPECT_EQ(shape->observation_size, 1);
  EXPECT_EQ(shape->max_episode_length, 2);
  EXPECT_EQ(shape->max_score, 10);
  const std::pair<std::vector<std::string>, std::string> refused[] = {
      {{"game.kind=LEVER", "learner.method=IQL"}, "'game.observation' must not be SAD"},
      {{"game.kind=LEVER", "game.observation=BELIEF", "game.players=3"},
       "'game.players' must be 2"},
      {{"game.kind=LEVER", "game.observation=BELIEF", "learner.method=SAD"},
       "'learner.method' must be IQL or VDN for the lever game"},
      {{"game.kind=MATRIX", "game.shuffle_color=true"}, "'game.shuffle_color'"},
  };
  for (const auto& [overrides, message] : refused) {
    auto config = ResolveRunConfig("", overrides);
    EXPECT_EQ(config.status().code(), absl::StatusCode::kInvalidArgument) << message;
    EXPECT_THAT(config.status().message(), HasSubstr(message));
  }
  // Agents trained with and without Other-Play play the same game.
  auto plain = ResolveRunConfig("", {});
  auto op = ResolveRunConfig("", {"game.shuffle_color=true"});
  ASSERT_TRUE(plain.ok() && op.ok());
  EXPECT_TRUE(SameGame(plain->game(), op->game()));
  // Only training environments shuffle.
  auto training = CreateTrainingEnvironment(op->game(), 3);
  auto evaluation = CreateEnvironment(op->game(), 3);
  ASSERT_TRUE(training.ok() && evaluation.ok());
  const auto* shuffled = dynamic_cast<const HanabiEnv*>(training->get());
  const auto* real = dynamic_cast<const HanabiEnv*>(evaluation->get());
  ASSERT_TRUE(shuffled != nullptr && real != nullptr);
  int permuted = 0;
  for (int game = 0; game < 20; ++game) {
    (*training)->Reset();
    (*evaluation)->Reset();
    for (int p = 0; p < 2; ++p) {
      permuted += !shuffled->color_permutation(p).is_identity();
      EXPECT_TRUE(real->color_permutation(p).is_identity());
    }
  }
  EXPECT_GT(permuted, 10);
  auto plain_training = CreateTrainingEnvironment(plain->game(), 3);
  ASSERT_TRUE(plain_training.ok());
  (*plain_training)->Reset();
  EXPECT_TRUE(dynamic_cast<const HanabiEnv&>(**plain_training).color_permutation(1).is_identity());
}

TEST(RunConfigTest, IqlEntriesHoldOneSeat) {
  auto iql =
      ResolveRunConfig("", {"learner.method=IQL", "game.observation=BELIEF", "game.players=3"});
  auto vdn =
      ResolveRunConfig("", {"learner.method=VDN", "game.observation=BELIEF", "game.players=3"});
  ASSERT_TRUE(iql.ok() && vdn.ok());
  EXPECT_EQ(SequenceShapeOf(*iql)->seats_per_sequence, 1);
  EXPECT_EQ(SequenceShapeOf(*vdn)->seats_per_sequence, 3);
  EXPECT_EQ(ShapeOf(iql->game())->seats_per_sequence, 3);
}

TEST(RunConfigTest, ShapesFollowTheGame) {
  auto sad = ResolveRunConfig("", {});
  ASSERT_TRUE(sad.ok());
  auto shape = ShapeOf(sad->game());
  ASSERT_TRUE(shape.ok());
  EXPECT_EQ(shape->num_players, 2);
  EXPECT_EQ(shape->num_actions, 21);
  EXPECT_EQ(shape->observation_size, 838);
  EXPECT_EQ(shape->packed_words, 12);
  EXPECT_EQ(shape->aux_slots, 5);
  EXPECT_EQ(shape->max_episode_length, 80);
  auto matrix = ResolveRunConfig("", {"game.kind=MATRIX", "replay.min_size_to_sample=10"});
  ASSERT_TRUE(matrix.ok()) << matrix.status();
  auto m = ShapeOf(matrix->game());
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->num_actions, 4);
  EXPECT_EQ(m->aux_slots, 0);
  EXPECT_EQ(m->max_episode_length, 2);
}

}  // namespace
}  // namespace hanabi
