#include "common/model/game_group.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "common/model/priority.h"

namespace hanabi {

int GreedyLegalAction(absl::Span<const float> q, uint64_t legal) {
  int best = -1;
  for (int a = 0; a < static_cast<int>(q.size()); ++a) {
    if (((legal >> a) & 1) && (best < 0 || q[a] > q[best])) best = a;
  }
  return best;
}

float ApeXEpsilon(int i, int m, double base, double alpha) {
  if (m <= 1) return static_cast<float>(base);
  return static_cast<float>(std::pow(base, 1.0 + alpha * i / (m - 1)));
}

float AnnealedEpsilon(float target, int64_t updates, int64_t anneal_updates) {
  if (anneal_updates <= 0 || updates >= anneal_updates) return target;
  const double left = 1.0 - static_cast<double>(std::max<int64_t>(updates, 0)) / anneal_updates;
  return static_cast<float>(target + (1.0 - target) * left);
}

GameGroup::GameGroup(std::vector<std::unique_ptr<Environment>> games, GameGroupOptions options)
    : games_(std::move(games)),
      options_(std::move(options)),
      learner_updates_(options_.learner_updates),
      rng_(options_.exploration_seed) {
  players_ = games_.front()->NumPlayers();
  obs_size_ = games_.front()->ObservationSize();
  num_actions_ = games_.front()->NumActions();
  slots_.resize(games_.size());
  for (int g = 0; g < num_games(); ++g) {
    Slot& slot = slots_[g];
    if (options_.record) slot.recorder = std::make_unique<EpisodeRecorder>(games_[g].get());
    if (options_.max_episodes > 0 && started_ >= options_.max_episodes) {
      slot.active = false;
      continue;
    }
    StartEpisode(g);
  }
  active_ = static_cast<int>(
      std::count_if(slots_.begin(), slots_.end(), [](const Slot& s) { return s.active; }));
}

void GameGroup::StartEpisode(int g) {
  Slot& slot = slots_[g];
  const float target = g < static_cast<int>(options_.epsilons.size()) ? options_.epsilons[g] : 0.0f;
  slot.epsilon = AnnealedEpsilon(target, learner_updates_, options_.epsilon_anneal_updates);
  slot.episode = started_;
  if (options_.episode_env) {
    games_[g] = options_.episode_env(started_);
    if (slot.recorder) slot.recorder = std::make_unique<EpisodeRecorder>(games_[g].get());
  }
  games_[g]->Reset();
  if (slot.recorder) slot.recorder->Begin();
  slot.q_taken.clear();
  slot.q_greedy.clear();
  slot.rewards.clear();
  ++started_;
  if (options_.on_reset) options_.on_reset(g, *games_[g]);
}

void GameGroup::WriteInputs(absl::Span<float> obs, absl::Span<float> legal) const {
  for (int g = 0; g < num_games(); ++g) {
    const Environment& env = *games_[g];
    env.WriteAllObservations(obs.subspan(static_cast<size_t>(g) * players_ * obs_size_,
                                         static_cast<size_t>(players_) * obs_size_));
    for (int p = 0; p < players_; ++p) {
      env.WriteLegalMask(
          p, legal.subspan(static_cast<size_t>(g * players_ + p) * num_actions_, num_actions_));
    }
  }
}

void GameGroup::Act(absl::Span<const float> q, int64_t weights_version,
                    std::vector<FinishedGame>* finished) {
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  for (int g = 0; g < num_games(); ++g) {
    Slot& slot = slots_[g];
    if (!slot.active) continue;
    Environment& env = *games_[g];
    const int acting = env.CurrentPlayer();
    int action = env.NoOpAction();
    int greedy = env.NoOpAction();
    for (int p = 0; p < players_; ++p) {
      const float* row = q.data() + static_cast<size_t>(g * players_ + p) * num_actions_;
      const uint64_t legal = env.LegalActions(p);
      const int best = GreedyLegalAction(absl::MakeConstSpan(row, num_actions_), legal);
      int executed = best;
      if (p == acting) {
        greedy = best;
        executed = best;
        if (slot.epsilon > 0 && uniform(rng_) < slot.epsilon) {
          const int count = __builtin_popcountll(legal);
          int pick = static_cast<int>(rng_() % count);
          for (int a = 0; a < num_actions_; ++a) {
            if (((legal >> a) & 1) && pick-- == 0) {
              executed = a;
              break;
            }
          }
        }
        action = executed;
      }
      if (slot.recorder) {
        slot.q_taken.push_back(row[executed]);
        slot.q_greedy.push_back(row[best]);
      }
    }
    if (slot.recorder) slot.recorder->RecordStep(action, greedy);
    if (options_.on_move) options_.on_move(g, env, action);
    // Legal by construction: both come from LegalActions of the acting seat.
    (void)env.Step(action, greedy);
    if (slot.recorder) {
      slot.recorder->RecordReward(env.Reward());
      slot.rewards.push_back(env.Reward());
    }
    if (!env.Terminal()) continue;
    if (options_.on_end) options_.on_end(g, env);
    FinishedGame done;
    done.game = g;
    done.episode = slot.episode;
    done.score = env.Score();
    done.steps = env.StepCount();
    done.epsilon = slot.epsilon;
    if (slot.recorder) {
      if (options_.seat_sequences) {
        const hanabi_sad::Episode whole = slot.recorder->Finish(options_.actor_id, 0, 0, done.score,
                                                                slot.epsilon, weights_version);
        for (int p = 0; p < players_; ++p) {
          hanabi_sad::Episode seat = SeatSequence(whole, p);
          seat.set_sequence(sequence_++);
          seat.set_initial_priority(InitialPriority(slot, done.steps, p));
          done.episodes.push_back(std::move(seat));
        }
      } else {
        done.episodes.push_back(slot.recorder->Finish(options_.actor_id, sequence_++,
                                                      InitialPriority(slot, done.steps, -1),
                                                      done.score, slot.epsilon, weights_version));
      }
    }
    finished->push_back(std::move(done));
    if (options_.max_episodes == 0 || started_ < options_.max_episodes) {
      StartEpisode(g);
    } else {
      slot.active = false;
      --active_;
    }
  }
}

float GameGroup::InitialPriority(const Slot& slot, int steps, int seat) const {
  auto value = [&](const std::vector<float>& per_seat, int t) {
    if (seat >= 0) return per_seat[static_cast<size_t>(t) * players_ + seat];
    float sum = 0;
    for (int p = 0; p < players_; ++p) sum += per_seat[static_cast<size_t>(t) * players_ + p];
    return sum;
  };
  const float gamma_pow_n = GammaPowN(options_.gamma, options_.n_step);
  std::vector<float> step_priorities(steps);
  for (int t = 0; t < steps; ++t) {
    const bool bootstrap = NStepBootstraps(t, steps, options_.n_step);
    step_priorities[t] = TransitionPriority(
        NStepReward(slot.rewards, t, options_.n_step, options_.gamma), bootstrap, gamma_pow_n,
        bootstrap ? value(slot.q_greedy, t + options_.n_step) : 0.0f, value(slot.q_taken, t));
  }
  return AggregatePriority(step_priorities);
}

}  // namespace hanabi
