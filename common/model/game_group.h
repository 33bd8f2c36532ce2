// K games that one thread steps in lockstep with one policy: the unit of acting shared by the
// actor, the learner's evaluation and the evaluation tool. Torch-free: the caller runs the
// network on the observations the group writes and hands back the Q-values.
//
// Each step: WriteInputs() writes every seat's observation and legal mask of every game into
// one contiguous buffer (row = game * players + seat); the caller runs one forward pass over
// those rows (carrying each row's recurrent state); Act() takes the dueled Q-values (the legal
// mask in the dueling head, common/r2d2_net.h), picks each
// acting seat's greedy and epsilon-greedy action (waiting seats take the no-op), steps every
// game (SAD: teammates receive the greedy action through the engine's greedy-action channel
// while the epsilon-greedy one is executed), records episodes, and reports the games that
// finished; those are reset at once and the caller must zero their rows' recurrent state.
#ifndef HANABI_SAD_COMMON_MODEL_GAME_GROUP_H_
#define HANABI_SAD_COMMON_MODEL_GAME_GROUP_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "common/hanabi/environment.h"
#include "common/wire/episode_recorder.h"
#include "proto/episode.pb.h"

namespace hanabi {

struct GameGroupOptions {
  // Exploration rate of each game (every player of a game uses the same); empty: greedy.
  std::vector<float> epsilons;
  // When > 0, an episode started after the learner's u-th update uses
  // AnnealedEpsilon(epsilons[g], u, epsilon_anneal_updates): u is learner_updates until
  // SetLearnerUpdates says otherwise.
  int64_t epsilon_anneal_updates = 0;
  int64_t learner_updates = 0;
  // Record whole episodes in wire form (the actor); off for evaluation.
  bool record = false;
  // IQL's unit of data: each finished game yields one seat sequence per seat (SeatSequence),
  // each with its own priority from that seat's Q alone; otherwise one whole episode whose
  // priority uses the sum over seats (the learner's loss, learner/td_loss.h).
  bool seat_sequences = false;
  int n_step = 3;
  double gamma = 0.999;
  // Episodes identify as (actor_id, incarnation, sequence); sequences count up from 0 per group
  // and the actor sets the incarnation, its own.
  std::string actor_id;
  uint64_t exploration_seed = 1;
  // Episodes to start in total (the first K included); 0: no limit. Once reached, finished
  // games stay finished (their rows keep the no-op) and done() becomes true when all are.
  int64_t max_episodes = 0;
  // Called before each executed move (game index, its environment before the step, action);
  // for recorders such as the hanab.live export.
  std::function<void(int, const Environment&, int)> on_move;
  // Called after each (re)set of a game (game index, its environment).
  std::function<void(int, const Environment&)> on_reset;
  // Called when a game ends, before it is reset (game index, its final state).
  std::function<void(int, const Environment&)> on_end;
  // When set, each episode gets an environment of its own before its reset, from its number
  // (0, 1, ... in start order): evaluation's one game per seed, as the reference evaluates.
  std::function<std::unique_ptr<Environment>(int64_t episode)> episode_env;
};

struct FinishedGame {
  int game = 0;
  int64_t episode = 0;  // its number in start order
  int score = 0;
  int steps = 0;
  float epsilon = 0;
  // When recording: the whole episode, or with seat_sequences one seat sequence per seat.
  std::vector<hanabi_sad::Episode> episodes;
};

class GameGroup {
 public:
  // `games` are K environments of the same game; each is reset here.
  GameGroup(std::vector<std::unique_ptr<Environment>> games, GameGroupOptions options);

  int num_games() const { return static_cast<int>(games_.size()); }
  int num_players() const { return players_; }
  int rows() const { return num_games() * players_; }
  int observation_size() const { return obs_size_; }
  int num_actions() const { return num_actions_; }
  bool done() const { return active_ == 0; }
  const Environment& game(int g) const { return *games_[g]; }

  // obs has rows() * observation_size() floats, legal rows() * num_actions().
  void WriteInputs(absl::Span<float> obs, absl::Span<float> legal) const;

  // q: rows() * num_actions() Q-values for the state WriteInputs described. Appends the games
  // that finished to `finished` (their episodes stamped with `weights_version`).
  void Act(absl::Span<const float> q, int64_t weights_version, std::vector<FinishedGame>* finished);

  // The learner's update count behind the weights in use: sets the annealed epsilon of the
  // episodes started from now on.
  void SetLearnerUpdates(int64_t updates) { learner_updates_ = updates; }

 private:
  struct Slot {
    bool active = true;
    float epsilon = 0;
    int64_t episode = 0;
    std::unique_ptr<EpisodeRecorder> recorder;
    // Per step and seat, for the initial priority: Q of the executed action and of the greedy
    // action; and the team reward.
    std::vector<float> q_taken;
    std::vector<float> q_greedy;
    std::vector<float> rewards;
  };
  void StartEpisode(int g);
  // The priority of the finished episode of `slot` (seat -1: summed over seats), or of one
  // seat's sequence, from common/priority.h's formulas with the acting Q-values (the online
  // network stands in for the reference's target network, see docs/architecture.md, the actor).
  float InitialPriority(const Slot& slot, int steps, int seat) const;

  std::vector<std::unique_ptr<Environment>> games_;
  GameGroupOptions options_;
  std::vector<Slot> slots_;
  int players_ = 0;
  int obs_size_ = 0;
  int num_actions_ = 0;
  int active_ = 0;
  int64_t started_ = 0;
  int64_t learner_updates_ = 0;
  uint64_t sequence_ = 0;
  std::mt19937_64 rng_;
};

// The acting greedy action: the legal action (bit a of `legal`) with the largest Q in `q`, the
// first on ties, as the reference's argmax((1 + q - min q) * legal). -1 when nothing is legal.
int GreedyLegalAction(absl::Span<const float> q, uint64_t legal);

// Ape-X exploration (the paper): slot i of m uses base^(1 + alpha * i / (m - 1)); with one
// slot, base itself.
float ApeXEpsilon(int i, int m, double base, double alpha);

// A linear anneal from 1 at update 0 to `target` at update `anneal_updates` (and after);
// `anneal_updates` 0: `target` throughout.
float AnnealedEpsilon(float target, int64_t updates, int64_t anneal_updates);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_GAME_GROUP_H_
