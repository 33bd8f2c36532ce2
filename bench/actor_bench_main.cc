// actor_bench: environment steps/s of the actor's acting loop (threads x games in lockstep,
// every step one batched forward pass for all threads on the shared device) and how busy that
// loop keeps the inference device. Prints JSON.
//
// The headline is device_busy_share: during the acting phases, the time the batcher's one
// thread spent inside forward passes over the wall time (at most 1 by construction; 1 means
// inference never waited for the games). Beside it, the ceiling: the same passes (every
// thread's rows) back to back on one thread. Ceiling and acting phases alternate (ceiling,
// actor, ceiling, actor, ...), so a machine that speeds up or slows down during the run shows
// in the phases' figures rather than skewing one side; each phase's figures are printed.
// Episodes are recorded as the actor records them, then dropped.
#include <atomic>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "actor/inference_batcher.h"
#include "common/model/game_group.h"
#include "common/model/net_options.h"
#include "common/wire/run_config.h"

ABSL_FLAG(int, threads, 2, "Acting threads.");
ABSL_FLAG(int, games_per_thread, 80, "Games per thread.");
ABSL_FLAG(double, seconds, 10, "Measuring time per phase.");
ABSL_FLAG(int, rounds, 2, "Ceiling-then-actor rounds.");
ABSL_FLAG(std::string, set, "",
          "Comma-separated run config overrides (default: the paper's "
          "2-player SAD network).");

namespace {

struct Phase {
  std::string kind;  // "ceiling" or "actor"
  double steps_per_s = 0;
  double episodes_per_s = 0;      // actor phases
  double device_busy_share = 0;   // actor phases
  double mean_forward_batch = 0;  // actor phases: rows per pass
};

// The forward passes alone: every thread's rows, back to back, carrying the state.
Phase Ceiling(hanabi::R2d2Net& net, const hanabi::R2d2Options& options, int threads, int games,
              int players, absl::Duration measure) {
  torch::NoGradGuard no_grad;
  const int rows = threads * games * players;
  const torch::Tensor obs = torch::rand({1, rows, options.observation_size}).round();
  const torch::Tensor legal = torch::ones({1, rows, options.num_actions});
  hanabi::R2d2Hidden hidden = net->InitialHidden(rows);
  net->Forward(obs, hidden, legal, hanabi::Pass::kActing);  // warm-up
  int64_t passes = 0;
  const absl::Time start = absl::Now();
  while (absl::Now() - start < measure) {
    hidden = net->Forward(obs, hidden, legal, hanabi::Pass::kActing).hidden;
    ++passes;
  }
  Phase phase;
  phase.kind = "ceiling";
  phase.steps_per_s = passes * threads * games / absl::ToDoubleSeconds(absl::Now() - start);
  return phase;
}

// What one acting thread of an actor phase counts, shared with the phase.
struct ActingCounters {
  std::atomic<bool> stop{false};
  std::atomic<int64_t> steps{0};
  std::atomic<int64_t> episodes{0};
};

// Acting thread `t` of `threads`: `games` games stepped in lockstep, as the actor's threads do,
// until counters->stop.
void ActingThread(hanabi::actor::InferenceBatcher& batcher, const hanabi_sad::RunConfig& config,
                  int t, int threads, int games, int players, int round, ActingCounters* counters) {
  hanabi::GameGroupOptions group_options;
  group_options.record = true;
  group_options.actor_id = "bench";
  std::vector<std::unique_ptr<hanabi::Environment>> envs;
  for (int g = 0; g < games; ++g) {
    group_options.epsilons.push_back(hanabi::ApeXEpsilon(t * games + g, threads * games, 0.1, 7));
    // Each round deals other games, so the phases do not replay the same deals.
    envs.push_back(*hanabi::CreateTrainingEnvironment(config.game(),
                                                      1 + round * threads * games + t * games + g));
  }
  hanabi::GameGroup group(std::move(envs), group_options);
  torch::Tensor obs = torch::empty({group.rows(), group.observation_size()});
  torch::Tensor legal = torch::empty({group.rows(), group.num_actions()});
  hanabi::R2d2Hidden hidden = batcher.InitialHidden(group.rows());
  std::vector<hanabi::FinishedGame> finished;
  while (!counters->stop) {
    group.WriteInputs(absl::MakeSpan(obs.data_ptr<float>(), obs.numel()),
                      absl::MakeSpan(legal.data_ptr<float>(), legal.numel()));
    auto reply = batcher.Infer({obs, legal, hidden});
    if (!reply.ok()) return;
    hidden = reply->hidden;
    finished.clear();
    group.Act(absl::MakeConstSpan(reply->q.data_ptr<float>(), reply->q.numel()), 0, &finished);
    for (const auto& f : finished) {
      hidden.h.narrow(1, f.game * players, players).zero_();
      hidden.c.narrow(1, f.game * players, players).zero_();
    }
    counters->steps += games;
    counters->episodes += static_cast<int64_t>(finished.size());
  }
}

// The acting loop, as the actor runs it (`threads` threads of `games` games, one batched
// forward pass), after a 2-second warm-up.
Phase Acting(hanabi::R2d2Net& net, const hanabi_sad::RunConfig& config, int threads, int games,
             int players, absl::Duration measure, int round) {
  hanabi::actor::InferenceBatcherOptions batcher_options;
  batcher_options.clients = threads;
  hanabi::actor::InferenceBatcher batcher(net, torch::kCPU, batcher_options);
  ActingCounters counters;
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t) {
    workers.emplace_back(
        [&, t] { ActingThread(batcher, config, t, threads, games, players, round, &counters); });
  }
  absl::SleepFor(absl::Seconds(2));  // warm-up
  const int64_t steps0 = counters.steps, episodes0 = counters.episodes;
  const auto stats0 = batcher.stats();
  const absl::Time start = absl::Now();
  absl::SleepFor(measure);
  const auto stats1 = batcher.stats();
  const double elapsed = absl::ToDoubleSeconds(absl::Now() - start);
  Phase phase;
  phase.kind = "actor";
  phase.steps_per_s = (counters.steps - steps0) / elapsed;
  phase.episodes_per_s = (counters.episodes - episodes0) / elapsed;
  phase.device_busy_share = (stats1.pass_ns - stats0.pass_ns) / 1e9 / elapsed;
  phase.mean_forward_batch = static_cast<double>(stats1.rows - stats0.rows) /
                             std::max<int64_t>(1, stats1.passes - stats0.passes);
  counters.stop = true;
  batcher.Close();
  for (auto& w : workers) w.join();
  return phase;
}

std::string PhaseJson(const Phase& p) {
  if (p.kind == "ceiling") {
    return absl::StrFormat("{\"phase\": \"ceiling\", \"steps_per_s\": %.0f}", p.steps_per_s);
  }
  return absl::StrFormat(
      "{\"phase\": \"actor\", \"steps_per_s\": %.0f, \"episodes_per_s\": %.1f, "
      "\"device_busy_share\": %.3f, \"mean_forward_batch\": %.1f}",
      p.steps_per_s, p.episodes_per_s, p.device_busy_share, p.mean_forward_batch);
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  std::vector<std::string> overrides;
  if (!absl::GetFlag(FLAGS_set).empty()) overrides = absl::StrSplit(absl::GetFlag(FLAGS_set), ',');
  auto config = hanabi::ResolveRunConfig("", overrides);
  if (!config.ok()) {
    std::fprintf(stderr, "%s\n", std::string(config.status().message()).c_str());
    return 2;
  }
  const int threads = absl::GetFlag(FLAGS_threads), games = absl::GetFlag(FLAGS_games_per_thread);
  const int rounds = absl::GetFlag(FLAGS_rounds);
  if (threads < 1 || games < 1 || rounds < 1 || absl::GetFlag(FLAGS_seconds) <= 0) {
    std::fprintf(stderr, "--threads, --games_per_thread, --rounds and --seconds must be > 0\n");
    return 2;
  }
  const absl::Duration measure = absl::Seconds(absl::GetFlag(FLAGS_seconds));
  const auto options = *hanabi::NetOptionsFor(*config);
  hanabi::R2d2Net net(options);
  const int players = hanabi::ShapeOf(config->game())->num_players;

  std::vector<Phase> phases;
  double ceiling_sum = 0, actor_sum = 0, episodes_sum = 0, busy_sum = 0, batch_sum = 0;
  for (int round = 0; round < rounds; ++round) {
    phases.push_back(Ceiling(net, options, threads, games, players, measure));
    ceiling_sum += phases.back().steps_per_s;
    std::fprintf(stderr, "%s\n", PhaseJson(phases.back()).c_str());
    phases.push_back(Acting(net, *config, threads, games, players, measure, round));
    actor_sum += phases.back().steps_per_s;
    episodes_sum += phases.back().episodes_per_s;
    busy_sum += phases.back().device_busy_share;
    batch_sum += phases.back().mean_forward_batch;
    std::fprintf(stderr, "%s\n", PhaseJson(phases.back()).c_str());
  }
  std::string phase_list;
  for (const Phase& p : phases) {
    absl::StrAppend(&phase_list, phase_list.empty() ? "" : ", ", PhaseJson(p));
  }
  std::printf(
      "{\"threads\": %d, \"games_per_thread\": %d, \"parameters\": %lld, \"rounds\": %d, "
      "\"device_busy_share\": %.3f, \"actor_steps_per_s\": %.0f, \"actor_episodes_per_s\": %.1f, "
      "\"ceiling_steps_per_s\": %.0f, \"actor_steps_per_ceiling_step\": %.3f, "
      "\"mean_forward_batch\": %.1f, \"phases\": [%s]}\n",
      threads, games, static_cast<long long>(options.NumParameters()), rounds, busy_sum / rounds,
      actor_sum / rounds, episodes_sum / rounds, ceiling_sum / rounds, actor_sum / ceiling_sum,
      batch_sum / rounds, phase_list.c_str());
  return 0;
}
