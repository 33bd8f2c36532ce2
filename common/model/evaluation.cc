#include "common/model/evaluation.h"

#include <cmath>
#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/model/game_group.h"
#include "common/model/torch_error.h"
#include "common/wire/run_config.h"

namespace hanabi {

EvaluationResult SummariseScores(const std::vector<int>& scores, int max_score) {
  EvaluationResult r;
  r.games = static_cast<int>(scores.size());
  r.max_score = max_score;
  r.histogram.assign(max_score + 1, 0);
  if (scores.empty()) return r;
  double sum = 0, sum_sq = 0;
  int perfect = 0;
  for (int s : scores) {
    sum += s;
    sum_sq += static_cast<double>(s) * s;
    perfect += s == max_score;
    ++r.histogram[std::clamp(s, 0, max_score)];
  }
  const double n = static_cast<double>(scores.size());
  r.mean_score = sum / n;
  const double variance =
      n > 1 ? std::max(0.0, (sum_sq - n * r.mean_score * r.mean_score) / (n - 1)) : 0;
  r.sem = std::sqrt(variance / n);
  r.perfect_rate = perfect / n;
  return r;
}

absl::StatusOr<std::unique_ptr<Environment>> EvaluationEnvironment(
    const hanabi_sad::GameConfig& game, uint32_t seed, int max_steps) {
  hanabi_sad::GameConfig played = game;
  played.set_max_episode_length(max_steps);  // HanabiEnv: 0 = no cut-off
  // The reference's HanabiEnv::reset draws once per player after the deal; the small games
  // ignore the draws.
  const int players = game.kind() == hanabi_sad::GameConfig::HANABI ? game.players() : 0;
  return CreateEnvironment(played, seed, players);
}

absl::StatusOr<EvaluationResult> EvaluateGreedy(const hanabi_sad::GameConfig& game,
                                                const std::vector<R2d2Net>& seat_nets,
                                                const EvaluationOptions& options) {
  if (options.num_games < 1 || options.parallel_games < 1 || options.max_steps < 0) {
    return absl::InvalidArgumentError(
        "evaluation needs num_games and parallel_games >= 1 and max_steps >= 0");
  }
  const int k = std::min(options.num_games, options.parallel_games);
  std::vector<std::unique_ptr<Environment>> envs;
  for (int g = 0; g < k; ++g) {
    ASSIGN_OR_RETURN(auto env, EvaluationEnvironment(game, options.seed, options.max_steps));
    envs.push_back(std::move(env));
  }
  const int players = envs.front()->NumPlayers();
  if (seat_nets.size() != 1 && static_cast<int>(seat_nets.size()) != players) {
    return absl::InvalidArgumentError(
        absl::StrCat("evaluation got ", seat_nets.size(), " networks for ", players, " seats"));
  }
  for (size_t s = 0; s < seat_nets.size(); ++s) {
    const R2d2Options& net = seat_nets[s]->options();
    if (net.observation_size != envs.front()->ObservationSize() ||
        net.num_actions != envs.front()->NumActions()) {
      return absl::FailedPreconditionError(
          absl::StrCat("the network for seat ", s, " takes ", net.observation_size,
                       " observation values and ", net.num_actions, " actions; this game has ",
                       envs.front()->ObservationSize(), " and ", envs.front()->NumActions()));
    }
  }
  const int max_score = envs.front()->MaxScore();
  GameGroupOptions group_options;
  group_options.max_episodes = options.num_games;
  // Each game's own dealing stream (its seed checked above: creating it cannot fail now).
  group_options.episode_env = [&](int64_t episode) {
    return *EvaluationEnvironment(game, options.seed + static_cast<uint32_t>(episode),
                                  options.max_steps);
  };
  // Each slot's moves: of the game in progress, and of the one that just ended (the slot's
  // next game starts within the same Act).
  std::vector<std::vector<int>> moves(k), ended(k);
  group_options.on_move = [&](int g, const Environment& env, int action) {
    if (options.games != nullptr) moves[g].push_back(action);
    if (options.on_move) options.on_move(g, env, action);
  };
  group_options.on_reset = options.on_reset;
  group_options.on_end = [&](int g, const Environment& env) {
    ended[g] = std::move(moves[g]);
    moves[g].clear();
    if (options.on_end) options.on_end(g, env);
  };
  GameGroup group(std::move(envs), group_options);

  auto net_of = [&](int seat) -> R2d2Net { return seat_nets[seat_nets.size() == 1 ? 0 : seat]; };
  const torch::Device device = net_of(0)->parameters().front().device();
  std::vector<R2d2Hidden> hidden(players);
  for (int p = 0; p < players; ++p) hidden[p] = net_of(p)->InitialHidden(k);
  std::vector<float> obs(static_cast<size_t>(group.rows()) * group.observation_size());
  std::vector<float> legal(static_cast<size_t>(group.rows()) * group.num_actions());
  std::vector<int> scores;
  std::vector<FinishedGame> finished;
  torch::NoGradGuard no_grad;
  try {
    while (!group.done()) {
      if (options.cancel != nullptr && *options.cancel) {
        return absl::CancelledError("evaluation cancelled");
      }
      group.WriteInputs(absl::MakeSpan(obs), absl::MakeSpan(legal));
      // [K, P, O] on the CPU; each seat's rows go through that seat's network.
      const torch::Tensor all =
          torch::from_blob(obs.data(), {k, players, group.observation_size()}).to(device);
      const torch::Tensor masks =
          torch::from_blob(legal.data(), {k, players, group.num_actions()}).to(device);
      torch::Tensor q_all = torch::empty({k, players, group.num_actions()});
      for (int p = 0; p < players; ++p) {
        R2d2Output out = net_of(p)->Forward(all.select(1, p).unsqueeze(0), hidden[p],
                                            masks.select(1, p).unsqueeze(0), Pass::kActing);
        hidden[p] = out.hidden;
        q_all.select(1, p).copy_(out.q.squeeze(0).to(torch::kCPU));
      }
      finished.clear();
      group.Act(absl::MakeConstSpan(q_all.data_ptr<float>(), q_all.numel()), 0, &finished);
      for (const FinishedGame& f : finished) {
        scores.push_back(f.score);
        if (options.games != nullptr) {
          options.games->push_back({f.episode, options.seed + static_cast<uint32_t>(f.episode),
                                    f.score, std::move(ended[f.game])});
        }
        for (int p = 0; p < players; ++p) {  // the next game in this slot starts afresh
          hidden[p].h.select(1, f.game).zero_();
          hidden[p].c.select(1, f.game).zero_();
        }
      }
    }
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("evaluation: ", TorchErrorMessage(e)));
  }
  return SummariseScores(scores, max_score);
}

}  // namespace hanabi
