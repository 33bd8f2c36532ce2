#include "common/wire/episode_validator.h"

#include <functional>
#include <limits>
#include <random>

#include "common/wire/episode_recorder.h"
#include "gmock/gmock.h"
#include "google/protobuf/unknown_field_set.h"
#include "gtest/gtest.h"
#include "tests/episode_fixtures.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

class EpisodeValidatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto config = ResolveRunConfig("", {});
    ASSERT_TRUE(config.ok());
    auto env = CreateEnvironment(config->game(), 7);
    ASSERT_TRUE(env.ok());
    env_ = *std::move(env);
    shape_ = *ShapeOf(config->game());
    std::mt19937_64 rng(3);
    episode_ = test_support::RecordRandomEpisode(env_.get(), &rng, "actor-0", 1);
  }

  // The validation error of the recorded episode after `edit`, and its reason.
  std::pair<std::string, std::string> ErrorAfter(
      const std::function<void(hanabi_sad::Episode&)>& edit) {
    hanabi_sad::Episode e = episode_;
    edit(e);
    std::string reason;
    const absl::Status s = ValidateEpisode(e, shape_, &reason);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    return {std::string(s.message()), reason};
  }

  std::unique_ptr<Environment> env_;
  GameShape shape_;
  hanabi_sad::Episode episode_;
};

TEST_F(EpisodeValidatorTest, AcceptsARecordedEpisode) {
  std::string reason;
  EXPECT_TRUE(ValidateEpisode(episode_, shape_, &reason).ok());
}

TEST_F(EpisodeValidatorTest, RejectsEachMismatchNamingIt) {
  using E = hanabi_sad::Episode;
  struct Case {
    std::function<void(E&)> edit;
    const char* reason;
    const char* message;
  };
  const Case cases[] = {
      {[](E& e) { e.clear_actor_id(); }, "actor_id", "actor_id: must be set"},
      {[](E& e) { e.set_num_players(3); }, "num_players", "3 seats, the run's entries hold 2"},
      {[](E& e) { e.set_seat(1); }, "seat", "seat 1 for an entry of 2 seats"},
      {[](E& e) { e.set_num_steps(0); }, "num_steps", "0 steps, expected 1 to 80"},
      {[](E& e) { e.set_num_steps(81); }, "num_steps", "81 steps"},
      {[](E& e) { e.mutable_observations()->set_dtype(hanabi_sad::DTYPE_FLOAT32); }, "observations",
       "dtype DTYPE_FLOAT32, expected DTYPE_UINT64"},
      {[](E& e) { e.mutable_observations()->set_shape(2, 11); }, "observations", "expected ["},
      {[](E& e) { e.mutable_observations()->mutable_data()->pop_back(); }, "observations",
       "data bytes"},
      {[](E& e) { (*e.mutable_actions()->mutable_data())[0] = 21; }, "actions", "action id 21"},
      {[](E& e) { (*e.mutable_greedy_actions()->mutable_data())[1] = 40; }, "greedy_actions",
       "action id 40"},
      {[](E& e) { (*e.mutable_actions()->mutable_data())[1] = 0; }, "actions",
       "not in that step's legal mask"},
      {[](E& e) { (*e.mutable_aux_targets()->mutable_data())[0] = 4; }, "aux_targets", "0-3"},
      {[](E& e) { e.mutable_rewards()->clear_shape(); }, "rewards", "shape []"},
      {[](E& e) {
         const float nan = std::numeric_limits<float>::quiet_NaN();
         std::memcpy(e.mutable_rewards()->mutable_data()->data(), &nan, 4);
       },
       "rewards", "not finite"},
      {[](E& e) {
         const float huge = 1e30f;  // finite, but no game pays it
         std::memcpy(e.mutable_rewards()->mutable_data()->data(), &huge, 4);
       },
       "rewards", "step 0 pays 1e+30; the game's rewards are within +/- 25"},
      {[](E& e) {
         // Every step within the bound, their sum not: more than the game can pay.
         const float twenty = 20;
         std::memcpy(e.mutable_rewards()->mutable_data()->data(), &twenty, 4);
         std::memcpy(e.mutable_rewards()->mutable_data()->data() + 4, &twenty, 4);
       },
       "rewards", "in all; a game pays at most 25"},
      {[](E& e) { e.set_initial_priority(-1); }, "initial_priority", "must be within [0, 10000]"},
      {[](E& e) { e.set_initial_priority(1e300); }, "initial_priority", "must be within [0, 10000]"},
      // The bounds checked before anything else.
      {[](E& e) { e.set_actor_id(std::string(kMaxActorIdBytes + 1, 'a')); }, "actor_id",
       "257 bytes; at most 256"},
      {[](E& e) {
         // A field number this build does not know, as a newer or broken client sends it.
         e.GetReflection()->MutableUnknownFields(&e)->AddVarint(999, 7);
       },
       "unknown_fields", "the episode holds fields this replay server does not know"},
      {[](E& e) {
         e.mutable_rewards()
             ->GetReflection()
             ->MutableUnknownFields(e.mutable_rewards())
             ->AddLengthDelimited(77, "x");
       },
       "unknown_fields", "rewards holds fields"},
      {[](E& e) { e.mutable_aux_targets()->mutable_data()->append(1 << 20, '\0'); },
       "episode_bytes", "bytes; an episode of this run's game takes at most"},
  };
  for (const Case& c : cases) {
    const auto [message, reason] = ErrorAfter(c.edit);
    EXPECT_EQ(reason, c.reason) << message;
    EXPECT_THAT(message, HasSubstr(c.message)) << c.reason;
  }
}

TEST_F(EpisodeValidatorTest, IqlEntriesAreSeatSequences) {
  auto iql = ResolveRunConfig("", {"learner.method=IQL", "game.observation=BELIEF"});
  ASSERT_TRUE(iql.ok()) << iql.status();
  const GameShape shape = *SequenceShapeOf(*iql);
  EXPECT_EQ(shape.seats_per_sequence, 1);
  auto env = CreateEnvironment(iql->game(), 7);
  ASSERT_TRUE(env.ok());
  std::mt19937_64 rng(3);
  const hanabi_sad::Episode whole =
      test_support::RecordRandomEpisode(env->get(), &rng, "actor-0", 1);
  std::string reason;
  const hanabi_sad::Episode seat = SeatSequence(whole, 1);
  EXPECT_TRUE(ValidateEpisode(seat, shape, &reason).ok()) << reason;
  // A whole episode is not an IQL entry, and a seat sequence is not a VDN one.
  EXPECT_THAT(ValidateEpisode(whole, shape, &reason).message(),
              HasSubstr("IQL stores seat sequences"));
  EXPECT_EQ(ValidateEpisode(SeatSequence(episode_, 1), shape_, &reason).code(),
            absl::StatusCode::kInvalidArgument);
  hanabi_sad::Episode outside = seat;
  outside.set_seat(2);
  EXPECT_EQ(reason, "num_players");
  EXPECT_THAT(ValidateEpisode(outside, shape, &reason).message(), HasSubstr("seat 2"));
}

TEST_F(EpisodeValidatorTest, AuxTargetsOnlyForGamesThatHaveThem) {
  auto matrix = ResolveRunConfig("", {"game.kind=MATRIX", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(matrix.ok());
  const GameShape shape = *ShapeOf(matrix->game());
  auto env = CreateEnvironment(matrix->game(), 1);
  ASSERT_TRUE(env.ok());
  std::mt19937_64 rng(1);
  hanabi_sad::Episode e = test_support::RecordRandomEpisode(env->get(), &rng, "m", 0);
  std::string reason;
  EXPECT_TRUE(ValidateEpisode(e, shape, &reason).ok());
  *e.mutable_aux_targets() = episode_.aux_targets();
  EXPECT_THAT(ValidateEpisode(e, shape, &reason).message(), HasSubstr("no auxiliary targets"));
  // A Hanabi episode sent to a matrix-game replay.
  EXPECT_EQ(ValidateEpisode(episode_, shape, &reason).code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace hanabi
