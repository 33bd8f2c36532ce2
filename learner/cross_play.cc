#include "learner/cross_play.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "common/base/status_macros.h"
#include "common/hanabi/hanabi_env.h"
#include "common/wire/run_config.h"
#include "learner/checkpoints.h"

namespace hanabi::learner {
namespace {

// A network of its own for a thread: LibTorch modules are not made for concurrent forwards.
R2d2Net CopyOf(const R2d2Net& net) {
  R2d2Net copy(net->options());
  torch::NoGradGuard no_grad;
  auto from = net->parameters();
  auto to = copy->parameters();
  for (size_t i = 0; i < from.size(); ++i) to[i].copy_(from[i]);
  copy->eval();
  return copy;
}

// A gnuplot single-quoted string.
std::string Quoted(const std::string& s) {
  return absl::StrCat("'", absl::StrReplaceAll(s, {{"'", "''"}}), "'");
}

// Writes `matrix` (rows of values) and the script `commands` (which plot the file named by the
// variable `data`) into a scratch directory and runs gnuplot on them.
absl::Status RunGnuplot(const std::vector<std::vector<double>>& matrix,
                        const std::string& commands) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    absl::StrCat("hanabi_gnuplot_", getpid(), "_", rand());
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot create ", dir.string()));
  {
    std::ofstream data(dir / "matrix.dat");
    for (const auto& row : matrix) data << absl::StrJoin(row, " ") << "\n";
    std::ofstream script(dir / "plot.gp");
    script << "data = " << Quoted((dir / "matrix.dat").string()) << "\n" << commands;
  }
  const std::string log = (dir / "gnuplot.log").string();
  const int rc = std::system(
      absl::StrCat("gnuplot ", Quoted((dir / "plot.gp").string()), " > ", Quoted(log), " 2>&1")
          .c_str());
  std::string output;
  if (rc != 0) {
    std::ifstream in(log);
    output.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::filesystem::remove_all(dir, ec);
  if (rc != 0) {
    return absl::InternalError(absl::StrCat(
        "gnuplot failed (deploy/setup.sh installs gnuplot-nox): exit ", rc, ": ", output));
  }
  return absl::OkStatus();
}

// The common part of both heatmaps: labelled cells, a white-to-blue scale.
std::string HeatmapCommands(const std::string& png, const std::string& title, int rows, int cols,
                            const std::vector<std::string>& xlabels,
                            const std::vector<std::string>& ylabels, double max_value,
                            const std::string& cell_label, const std::string& xname,
                            const std::string& yname) {
  auto tics = [](const std::vector<std::string>& labels) {
    std::vector<std::string> parts;
    for (size_t i = 0; i < labels.size(); ++i) {
      parts.push_back(absl::StrCat(Quoted(labels[i]), " ", i));
    }
    return absl::StrCat("(", absl::StrJoin(parts, ", "), ")");
  };
  const int size = std::clamp(60 * std::max(rows, cols) + 200, 500, 1800);
  return absl::StrCat(
      "set terminal pngcairo noenhanced size ", size, ",", size, " font 'DejaVu Sans,10'\n",
      "set output ", Quoted(png), "\n", "set title ", Quoted(title), "\n", "unset key\n",
      "set xrange [-0.5:", cols - 0.5, "]\n", "set yrange [", rows - 0.5, ":-0.5]\n", "set xtics ",
      tics(xlabels), " rotate by 90 right\n", "set ytics ", tics(ylabels), "\n", "set xlabel ",
      Quoted(xname), "\n", "set ylabel ", Quoted(yname), "\n", "set cbrange [0:", max_value, "]\n",
      "set palette defined (0 '#ffffff', 1 '#9ecae1', 2 '#08519c')\n",
      "plot data matrix with image, data matrix using 1:2:(", cell_label, ") with labels\n");
}

}  // namespace

absl::StatusOr<CrossPlayTable> PlayCrossPlay(const std::vector<std::string>& checkpoints,
                                             const EvaluationOptions& options, int jobs) {
  if (checkpoints.size() < 2) {
    return absl::InvalidArgumentError("cross-play needs at least 2 checkpoints");
  }
  if (jobs < 1) return absl::InvalidArgumentError("cross-play needs at least 1 job");
  std::vector<CheckpointPolicy> policies;
  CrossPlayTable table;
  for (const std::string& path : checkpoints) {
    ASSIGN_OR_RETURN(CheckpointPolicy policy, ReadCheckpointPolicy(path));
    if (!policies.empty() && !SameGame(policy.config.game(), policies.front().config.game())) {
      return absl::FailedPreconditionError(
          absl::StrCat(policy.path, " plays another game: ", GameIdentity(policy.config.game()),
                       " vs ", GameIdentity(policies.front().config.game())));
    }
    table.agents.push_back(absl::StrCat(policy.path, " (update ", policy.updates, ")"));
    policies.push_back(std::move(policy));
  }
  const hanabi_sad::GameConfig& game = policies.front().config.game();
  if (game.kind() == hanabi_sad::GameConfig::HANABI && game.players() != 2) {
    return absl::FailedPreconditionError(absl::StrCat(
        "cross-play tables are of 2-player games; these play ", game.players(), " players"));
  }
  const int n = static_cast<int>(policies.size());
  table.games_per_cell = options.num_games;
  table.seed = options.seed;
  table.cells.assign(n, std::vector<EvaluationResult>(n));
  // The jobs share the cores: LibTorch's own threads would only contend with them.
  if (jobs > 1) torch::set_num_threads(1);
  std::atomic<int> next{0};
  absl::Mutex mu;
  absl::Status failure;
  const absl::Time start = absl::Now();
  auto work = [&] {
    std::vector<R2d2Net> nets;
    for (const CheckpointPolicy& p : policies) nets.push_back(CopyOf(p.net));
    for (int cell = next++; cell < n * n; cell = next++) {
      const int row = cell / n, col = cell % n;
      absl::StatusOr<EvaluationResult> result =
          EvaluateGreedy(game, {nets[row], nets[col]}, options);
      absl::MutexLock lock(&mu);
      if (!result.ok()) {
        if (failure.ok()) failure = result.status();
        return;
      }
      table.cells[row][col] = *std::move(result);
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::min(jobs, n * n); ++j) threads.emplace_back(work);
  for (std::thread& t : threads) t.join();
  RETURN_IF_ERROR(failure);
  table.seconds = absl::ToDoubleSeconds(absl::Now() - start);
  return table;
}

std::string CrossPlayText(const CrossPlayTable& table) {
  const int n = static_cast<int>(table.cells.size());
  std::string header = absl::StrFormat("%-6s", "name"), rule = "------";
  for (int j = 0; j < n; ++j) {
    absl::StrAppendFormat(&header, "%7s", absl::StrCat("M", j));
    absl::StrAppend(&rule, "  -----");
  }
  absl::StrAppendFormat(&header, "%8s", "mean");
  absl::StrAppend(&rule, "  ------");
  std::string out = absl::StrCat("self-play & cross-play (", table.games_per_cell,
                                 " games per cell, seed ", table.seed, ")\n",
                                 std::string(rule.size(), '-'), "\n", header, "\n", rule, "\n");
  for (int i = 0; i < n; ++i) {
    double sum = 0;
    absl::StrAppendFormat(&out, "%-6s", absl::StrCat("M", i));
    for (int j = 0; j < n; ++j) {
      absl::StrAppendFormat(&out, "%7.2f", table.cells[i][j].mean_score);
      sum += table.cells[i][j].mean_score;
    }
    absl::StrAppendFormat(&out, "%8.2f\n", sum / n);
  }
  absl::StrAppend(&out, "\nrows play seat 0, columns seat 1; the mean is over the row\n");
  for (int i = 0; i < n; ++i) absl::StrAppend(&out, "M", i, " = ", table.agents[i], "\n");
  return out;
}

std::string CrossPlayJson(const CrossPlayTable& table) {
  auto matrix = [&](auto field) {
    std::vector<std::string> rows;
    for (const auto& row : table.cells) {
      std::vector<std::string> values;
      for (const EvaluationResult& cell : row)
        values.push_back(absl::StrFormat("%.4f", field(cell)));
      rows.push_back(absl::StrCat("[", absl::StrJoin(values, ", "), "]"));
    }
    return absl::StrCat("[", absl::StrJoin(rows, ", "), "]");
  };
  std::vector<std::string> agents;
  for (const std::string& a : table.agents) {
    agents.push_back(
        absl::StrCat("\"", absl::StrReplaceAll(a, {{"\\", "\\\\"}, {"\"", "\\\""}}), "\""));
  }
  const int n = static_cast<int>(table.cells.size());
  const double games = static_cast<double>(n) * n * table.games_per_cell;
  return absl::StrCat(
      "{\"agents\": [", absl::StrJoin(agents, ", "),
      "], \"games_per_cell\": ", table.games_per_cell, ", \"seed\": ", table.seed,
      ", \"seconds\": ", absl::StrFormat("%.1f", table.seconds),
      ", \"games_per_s\": ", absl::StrFormat("%.1f", table.seconds > 0 ? games / table.seconds : 0),
      ", \"mean\": ", matrix([](const EvaluationResult& r) { return r.mean_score; }),
      ", \"sem\": ", matrix([](const EvaluationResult& r) { return r.sem; }),
      ", \"perfect_rate\": ", matrix([](const EvaluationResult& r) { return r.perfect_rate; }),
      "}\n");
}

absl::Status DrawCrossPlay(const CrossPlayTable& table, const std::string& png) {
  const int n = static_cast<int>(table.cells.size());
  std::vector<std::vector<double>> means(n, std::vector<double>(n));
  std::vector<std::string> labels;
  int max_score = 1;
  for (int i = 0; i < n; ++i) {
    labels.push_back(absl::StrCat("M", i));
    for (int j = 0; j < n; ++j) {
      means[i][j] = table.cells[i][j].mean_score;
      max_score = std::max(max_score, table.cells[i][j].max_score);
    }
  }
  return RunGnuplot(means, HeatmapCommands(png,
                                           absl::StrCat("self-play and cross-play: mean score (",
                                                        table.games_per_cell, " games per cell)"),
                                           n, n, labels, labels, max_score, "sprintf('%.1f', $3)",
                                           "seat 1", "seat 0"));
}

ActionMatrix ConditionalActions(const std::vector<GameRecord>& games,
                                const hanabi_sad::GameConfig& game, int num_actions) {
  ActionMatrix m;
  // Move names from HLE's move ids: discards and plays by slot, hints by colour or rank (and
  // target offset with more than 2 players), then the no-op.
  auto env = CreateEnvironment(game, 1);
  const auto* hanabi = env.ok() ? dynamic_cast<const HanabiEnv*>(env->get()) : nullptr;
  if (hanabi != nullptr) {
    const Game& g = hanabi->game();
    const char* colours = "RYGWB";
    const int hand = g.hand_size(), targets = g.num_players() - 1;
    for (int s = 0; s < hand; ++s) m.labels.push_back(absl::StrCat("discard ", s + 1));
    for (int s = 0; s < hand; ++s) m.labels.push_back(absl::StrCat("play ", s + 1));
    for (int t = 1; t <= targets; ++t) {
      for (int c = 0; c < g.num_colors(); ++c) {
        m.labels.push_back(absl::StrCat("hint ", std::string(1, colours[c % 5]),
                                        targets > 1 ? absl::StrCat(" +", t) : ""));
      }
    }
    for (int t = 1; t <= targets; ++t) {
      for (int r = 0; r < g.num_ranks(); ++r) {
        m.labels.push_back(absl::StrCat("hint ", r + 1, targets > 1 ? absl::StrCat(" +", t) : ""));
      }
    }
  }
  if (static_cast<int>(m.labels.size()) != num_actions - 1) {
    m.labels.clear();
    for (int a = 0; a < num_actions - 1; ++a) m.labels.push_back(absl::StrCat("move ", a));
  }
  m.labels.push_back("no-op");
  m.share.assign(num_actions, std::vector<double>(num_actions, 0.0));
  m.row_counts.assign(num_actions, 0);
  for (const GameRecord& g : games) {
    for (size_t t = 1; t < g.moves.size(); ++t) {
      const int prev = g.moves[t - 1], next = g.moves[t];
      if (prev < 0 || prev >= num_actions || next < 0 || next >= num_actions) continue;
      m.share[prev][next] += 1;
      ++m.row_counts[prev];
    }
  }
  for (int a = 0; a < num_actions; ++a) {
    if (m.row_counts[a] == 0) continue;
    for (double& v : m.share[a]) v /= static_cast<double>(m.row_counts[a]);
  }
  return m;
}

absl::Status DrawActionMatrix(const ActionMatrix& matrix, const std::string& title,
                              const std::string& png) {
  // The no-op never follows or precedes a move of the acting seat: left out of the picture.
  const int n = static_cast<int>(matrix.labels.size()) - 1;
  std::vector<std::vector<double>> percent(n, std::vector<double>(n));
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) percent[i][j] = 100 * matrix.share[i][j];
  }
  const std::vector<std::string> labels(matrix.labels.begin(), matrix.labels.begin() + n);
  return RunGnuplot(
      percent,
      HeatmapCommands(png, title, n, n, labels, labels, 100, "$3 >= 0.5 ? sprintf('%.0f', $3) : ''",
                      "move (percent of the row)", "the partner's previous move"));
}

}  // namespace hanabi::learner
