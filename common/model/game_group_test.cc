#include "common/model/game_group.h"

#include <cmath>
#include <cstring>

#include "common/hanabi/matrix_game.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

std::vector<std::unique_ptr<Environment>> MatrixGames(int k, uint32_t seed) {
  std::vector<std::unique_ptr<Environment>> games;
  for (int g = 0; g < k; ++g) {
    MatrixGameOptions options;
    options.seed = seed + g;
    games.push_back(std::make_unique<MatrixGameEnv>(options));
  }
  return games;
}

// Q-values that prefer `action` for every row (the no-op gets the highest of all, to check
// that acting seats never pick it and waiting seats must).
std::vector<float> Prefer(const GameGroup& group, int action) {
  std::vector<float> q(group.rows() * group.num_actions(), 0.0f);
  for (int r = 0; r < group.rows(); ++r) {
    q[r * group.num_actions() + action] = 1.0f;
    q[r * group.num_actions() + group.num_actions() - 1] = 5.0f;  // the no-op
  }
  return q;
}

TEST(GameGroupTest, WritesEverySeatsObservationAndLegalMaskInRowOrder) {
  GameGroup group(MatrixGames(3, 1), {});
  ASSERT_EQ(group.rows(), 6);
  std::vector<float> obs(group.rows() * group.observation_size());
  std::vector<float> legal(group.rows() * group.num_actions());
  group.WriteInputs(absl::MakeSpan(obs), absl::MakeSpan(legal));
  for (int g = 0; g < 3; ++g) {
    std::vector<float> expected(group.observation_size());
    for (int p = 0; p < 2; ++p) {
      group.game(g).WriteObservation(p, absl::MakeSpan(expected));
      EXPECT_EQ(0, std::memcmp(expected.data(), &obs[(g * 2 + p) * group.observation_size()],
                               expected.size() * sizeof(float)));
    }
    // Player 0 acts first: actions 0..2 legal; player 1 waits: only the no-op.
    EXPECT_EQ(legal[(g * 2) * 4 + 0], 1.0f);
    EXPECT_EQ(legal[(g * 2) * 4 + 3], 0.0f);
    EXPECT_EQ(legal[(g * 2 + 1) * 4 + 0], 0.0f);
    EXPECT_EQ(legal[(g * 2 + 1) * 4 + 3], 1.0f);
  }
}

TEST(GameGroupTest, GreedyPlayFollowsTheLegalArgmaxAndReportsFinishedGames) {
  GameGroupOptions options;
  options.record = true;
  options.actor_id = "t";
  GameGroup group(MatrixGames(4, 7), options);
  std::vector<FinishedGame> finished;
  const std::vector<float> q = Prefer(group, 1);  // the middle action: 8 points on every deal
  group.Act(q, 3, &finished);
  EXPECT_TRUE(finished.empty());
  group.Act(q, 3, &finished);
  ASSERT_EQ(finished.size(), 4u);
  for (const FinishedGame& f : finished) {
    EXPECT_EQ(f.score, 8);
    EXPECT_EQ(f.steps, 2);
    ASSERT_EQ(f.episodes.size(), 1u);
    const hanabi_sad::Episode& e = f.episodes[0];
    EXPECT_EQ(e.num_steps(), 2);
    EXPECT_EQ(e.weights_version(), 3);
    // Executed actions: player 0 plays 1 then waits; player 1 waits then plays 1.
    EXPECT_EQ(e.actions().data(), std::string("\x01\x03\x03\x01", 4));
    EXPECT_EQ(e.greedy_actions().data(), e.actions().data());
  }
  // Sequences count up within the group.
  EXPECT_EQ(finished[0].episodes[0].sequence(), 0u);
  EXPECT_EQ(finished[3].episodes[0].sequence(), 3u);
}

TEST(GameGroupTest, SeatSequencesSplitEachGameIntoOneEntryPerSeat) {
  GameGroupOptions options;
  options.record = true;
  options.seat_sequences = true;
  options.actor_id = "t";
  GameGroup group(MatrixGames(2, 7), options);
  std::vector<FinishedGame> finished;
  const std::vector<float> q = Prefer(group, 1);
  group.Act(q, 0, &finished);
  group.Act(q, 0, &finished);
  ASSERT_EQ(finished.size(), 2u);
  ASSERT_EQ(finished[0].episodes.size(), 2u);
  for (int seat = 0; seat < 2; ++seat) {
    const hanabi_sad::Episode& e = finished[0].episodes[seat];
    EXPECT_EQ(e.num_players(), 1);
    EXPECT_EQ(e.seat(), seat);
    EXPECT_EQ(e.num_steps(), 2);
    EXPECT_EQ(e.observations().shape(1), 1);
    // Seat 0 plays 1 then waits (the no-op 3); seat 1 waits then plays 1.
    EXPECT_EQ(e.actions().data(),
              seat == 0 ? std::string("\x01\x03", 2) : std::string("\x03\x01", 2));
    EXPECT_EQ(e.rewards().data(), finished[0].episodes[0].rewards().data());
  }
  // Every seat sequence has an identity of its own.
  EXPECT_EQ(finished[0].episodes[1].sequence(), 1u);
  EXPECT_EQ(finished[1].episodes[1].sequence(), 3u);
}

TEST(GameGroupTest, TeammatesSeeTheGreedyActionWhileTheExploringOneIsExecuted) {
  GameGroupOptions options;
  options.epsilons = {1.0f};  // always explore
  options.exploration_seed = 3;
  GameGroup group(MatrixGames(1, 1), options);
  const std::vector<float> q = Prefer(group, 2);
  int differing = 0;
  for (int episode = 0; episode < 40; ++episode) {
    std::vector<FinishedGame> finished;
    group.Act(q, 0, &finished);
    std::vector<float> obs(group.rows() * group.observation_size());
    std::vector<float> legal(group.rows() * group.num_actions());
    group.WriteInputs(absl::MakeSpan(obs), absl::MakeSpan(legal));
    const float* seen = &obs[group.observation_size()];  // player 1's observation
    EXPECT_EQ(seen[7 + 2], 1.0f) << "the greedy slot holds player 0's greedy action";
    if (seen[4 + 2] != 1.0f) ++differing;  // the executed action was another one
    group.Act(q, 0, &finished);
    ASSERT_EQ(finished.size(), 1u);
  }
  EXPECT_GT(differing, 10);
}

TEST(GameGroupTest, AnnealedEpsilonFallsLinearlyFromOneToTheTarget) {
  EXPECT_FLOAT_EQ(AnnealedEpsilon(0.05f, 0, 0), 0.05f) << "no anneal";
  EXPECT_FLOAT_EQ(AnnealedEpsilon(0.05f, 0, 100), 1.0f);
  EXPECT_FLOAT_EQ(AnnealedEpsilon(0.05f, 50, 100), 0.525f);
  EXPECT_FLOAT_EQ(AnnealedEpsilon(0.05f, 100, 100), 0.05f);
  EXPECT_FLOAT_EQ(AnnealedEpsilon(0.05f, 5000, 100), 0.05f);
  EXPECT_FLOAT_EQ(AnnealedEpsilon(0.0f, 25, 100), 0.75f);
}

TEST(GameGroupTest, AnEpisodeExploresWithTheEpsilonOfTheUpdateItStartedAt) {
  GameGroupOptions options;
  options.epsilons = {0.1f};
  options.epsilon_anneal_updates = 1000;
  options.learner_updates = 500;  // a resumed run: the first episode is half-way already
  GameGroup group(MatrixGames(1, 1), options);
  const std::vector<float> q = Prefer(group, 2);
  std::vector<FinishedGame> finished;
  group.Act(q, 0, &finished);
  group.SetLearnerUpdates(2000);  // mid-episode: this episode keeps its epsilon
  group.Act(q, 0, &finished);
  group.Act(q, 0, &finished);
  group.Act(q, 0, &finished);
  ASSERT_EQ(finished.size(), 2u);
  EXPECT_FLOAT_EQ(finished[0].epsilon, 0.55f);
  EXPECT_FLOAT_EQ(finished[1].epsilon, 0.1f) << "started after update 2000, past the anneal";
}

TEST(GameGroupTest, InitialPriorityIsTheLearnersFormulaOnTheActorsQValues) {
  GameGroupOptions options;
  options.record = true;
  options.n_step = 1;
  options.gamma = 0.5;
  GameGroup group(MatrixGames(1, 1), options);
  std::vector<FinishedGame> finished;
  // Step 0: seat 0 plays 1 (Q 2), seat 1 no-op (Q 0.5); greedy Q equal to those.
  std::vector<float> q0 = {0, 2, 1, 9, 0, 0, 0, 0.5f};
  group.Act(q0, 0, &finished);
  // Step 1: seat 0 no-op (Q 1), seat 1 plays 1 (Q 3).
  std::vector<float> q1 = {0, 0, 0, 1, 0, 3, 0, 9};
  group.Act(q1, 0, &finished);
  ASSERT_EQ(finished.size(), 1u);
  // VDN sums: Q_0 = 2.5, Q_1 = 4; reward 0 then 8. delta_0 = 0 + 0.5 * 4 - 2.5 = -0.5,
  // delta_1 = 8 - 4 = 4. Priority = 0.9 * 4 + 0.1 * (0.5 + 4) / 2.
  EXPECT_NEAR(finished[0].episodes[0].initial_priority(), 0.9 * 4 + 0.1 * 4.5 / 2, 1e-5);

  // IQL's seat sequences: each seat's own Q. Seat 0: delta_0 = 0 + 0.5 * 1 - 2 = -1.5,
  // delta_1 = 8 - 1 = 7; seat 1: delta_0 = 0.5 * 3 - 0.5 = 1, delta_1 = 8 - 3 = 5.
  options.seat_sequences = true;
  GameGroup iql(MatrixGames(1, 1), options);
  finished.clear();
  iql.Act(q0, 0, &finished);
  iql.Act(q1, 0, &finished);
  ASSERT_EQ(finished.size(), 1u);
  EXPECT_NEAR(finished[0].episodes[0].initial_priority(), 0.9 * 7 + 0.1 * 8.5 / 2, 1e-5);
  EXPECT_NEAR(finished[0].episodes[1].initial_priority(), 0.9 * 5 + 0.1 * 6 / 2, 1e-5);
}

TEST(GameGroupTest, StopsStartingGamesAtMaxEpisodes) {
  GameGroupOptions options;
  options.max_episodes = 5;
  GameGroup group(MatrixGames(3, 1), options);
  std::vector<FinishedGame> finished;
  const std::vector<float> q = Prefer(group, 0);
  while (!group.done()) group.Act(q, 0, &finished);
  EXPECT_EQ(finished.size(), 5u);
}

TEST(GameGroupTest, ApeXEpsilonsSpanBaseToBaseToTheEighth) {
  EXPECT_FLOAT_EQ(ApeXEpsilon(0, 80, 0.1, 7), 0.1f);
  EXPECT_NEAR(ApeXEpsilon(79, 80, 0.1, 7), 1e-8, 1e-12);
  EXPECT_NEAR(ApeXEpsilon(40, 81, 0.1, 7), std::pow(0.1, 4.5), 1e-9);
  EXPECT_FLOAT_EQ(ApeXEpsilon(0, 1, 0.1, 7), 0.1f);
}

}  // namespace
}  // namespace hanabi
