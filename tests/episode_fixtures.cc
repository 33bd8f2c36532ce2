#include "tests/episode_fixtures.h"

#include <vector>

#include "common/wire/episode_recorder.h"

namespace hanabi::test_support {

hanabi_sad::Episode RecordRandomEpisode(Environment* env, std::mt19937_64* rng,
                                        const std::string& actor_id, uint64_t sequence) {
  EpisodeRecorder recorder(env);
  env->Reset();
  recorder.Begin();
  while (!env->Terminal()) {
    uint64_t legal = env->LegalActions(env->CurrentPlayer());
    std::vector<int> actions;
    for (int a = 0; legal != 0; ++a, legal >>= 1) {
      if (legal & 1) actions.push_back(a);
    }
    const int action = actions[(*rng)() % actions.size()];
    recorder.RecordStep(action, action);
    (void)env->Step(action, action);  // legal by construction
    recorder.RecordReward(env->Reward());
  }
  return recorder.Finish(actor_id, sequence, /*initial_priority=*/1.0f, env->Score(),
                         /*epsilon=*/1.0f, /*weights_version=*/0);
}

hanabi_sad::Episode RecordLongEpisode(HanabiEnv* env, std::mt19937_64* rng,
                                      const std::string& actor_id, uint64_t sequence) {
  EpisodeRecorder recorder(env);
  env->Reset();
  recorder.Begin();
  const Game& g = env->game();
  while (!env->Terminal()) {
    const State& s = env->state();
    const uint64_t legal = s.LegalMoves();
    const int p = s.CurrentPlayer();
    int move = -1;
    for (int i = 0; i < s.HandCount(p) && move < 0; ++i) {
      const int card = s.Card(p, i);
      if (s.Firework(g.CardColor(card)) == g.CardRank(card)) move = g.hand_size() + i;
    }
    const uint64_t hints = legal >> (2 * g.hand_size()) << (2 * g.hand_size());
    if (move < 0 && hints != 0 && (*rng)() % 3 != 0) {
      std::vector<int> options;
      for (int a = 0; a < 64; ++a) {
        if ((hints >> a) & 1) options.push_back(a);
      }
      move = options[(*rng)() % options.size()];
    }
    if (move < 0) move = __builtin_ctzll(legal);  // discard slot 0 when allowed, else play it
    recorder.RecordStep(move, move);
    (void)env->Step(move, move);
    recorder.RecordReward(env->Reward());
  }
  return recorder.Finish(actor_id, sequence, 1.0f + static_cast<float>((*rng)() % 100) / 10.0f,
                         env->Score(), 0.0f, 0);
}

}  // namespace hanabi::test_support
