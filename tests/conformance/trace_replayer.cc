#include "tests/conformance/trace_replayer.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/base/status_macros.h"
#include "common/hanabi/color_permutation.h"
#include "common/hanabi/hanabi_env.h"
#include "nlohmann/json.hpp"
#include "tests/data_files.h"

namespace hanabi {
namespace {

using Json = nlohmann::json;

absl::StatusOr<std::vector<std::string>> ReadLines(const std::string& path) {
  ASSIGN_OR_RETURN(auto data, ReadDataFile(path));
  std::vector<std::string> lines = absl::StrSplit(data, '\n', absl::SkipWhitespace());
  return lines;
}

const char* StatusName(EndStatus s) {
  switch (s) {
    case EndStatus::kNotFinished:
      return "not_finished";
    case EndStatus::kOutOfLifeTokens:
      return "out_of_life_tokens";
    case EndStatus::kOutOfCards:
      return "out_of_cards";
    case EndStatus::kCompletedFireworks:
      return "completed_fireworks";
  }
  return "?";
}

// An expected observation decoded from the trace's text form.
absl::StatusOr<std::vector<float>> DecodeObservation(const std::string& text, bool sad,
                                                     int length) {
  std::vector<float> v(length, 0.0f);
  if (!sad) {
    if (static_cast<int>(text.size()) != (length + 3) / 4) {
      return absl::InvalidArgumentError(absl::StrCat("canonical observation has ", text.size(),
                                                     " hex digits; expected ", (length + 3) / 4));
    }
    for (int i = 0; i < length; ++i) {
      int digit = 0;
      const char c = text[i / 4];
      if (c >= '0' && c <= '9') {
        digit = c - '0';
      } else if (c >= 'a' && c <= 'f') {
        digit = c - 'a' + 10;
      } else if (c >= 'A' && c <= 'F') {
        digit = c - 'A' + 10;
      } else {
        return absl::InvalidArgumentError(absl::StrCat("bad hex digit '", std::string(1, c), "'"));
      }
      v[i] = (digit >> (3 - i % 4)) & 1 ? 1.0f : 0.0f;
    }
    return v;
  }
  const size_t bar = text.find('|');
  int declared = 0;
  if (bar == std::string::npos || !absl::SimpleAtoi(text.substr(0, bar), &declared) ||
      declared != length) {
    return absl::InvalidArgumentError(
        absl::StrCat("SAD observation does not start with \"", length, "|\""));
  }
  for (absl::string_view item : absl::StrSplit(text.substr(bar + 1), ',', absl::SkipEmpty())) {
    std::pair<std::string, std::string> kv = absl::StrSplit(item, ':');
    int index = 0;
    float value = 1.0f;
    if (!absl::SimpleAtoi(kv.first, &index) || index < 0 || index >= length ||
        (!kv.second.empty() && !absl::SimpleAtof(kv.second, &value))) {
      return absl::InvalidArgumentError(absl::StrCat("bad SAD observation item '", item, "'"));
    }
    v[index] = value;
  }
  return v;
}

// Replays one file's games in one mode.
class Replayer {
 public:
  Replayer(std::string file, const Json& config, bool from_seed)
      : file_(std::move(file)), config_(config), from_seed_(from_seed) {}

  absl::Status Init() {
    std::map<std::string, std::string> params;
    for (const auto& [key, value] : config_.at("params").items()) {
      params[key] = value.get<std::string>();
    }
    auto game_params = GameParameters::FromMap(params);
    if (!game_params.ok()) return Error("config", game_params.status().message());
    sad_ = config_.at("encoding").get<std::string>() == "sad";
    colour_shuffled_ = config_.value("shuffle_color", false);
    HanabiEnvOptions options;
    options.params = *game_params;
    options.observation = sad_ ? ObservationKind::kSad : ObservationKind::kCanonical;
    options.max_episode_length = 0;  // traces play every game to its natural end
    auto env = HanabiEnv::Create(options);
    if (!env.ok()) return Error("config", env.status().message());
    env_ = *std::move(env);
    const Game& g = env_->game();
    obs_len_ = config_.at("obs_len").get<int>();
    if (obs_len_ != env_->ObservationSize()) {
      return Error("config", absl::StrCat("obs_len ", obs_len_, " but the engine's ",
                                          sad_ ? "SAD" : "canonical", " encoding has ",
                                          env_->ObservationSize()));
    }
    if (config_.at("num_moves").get<int>() != g.max_moves()) {
      return Error("config", absl::StrCat("num_moves ", config_.at("num_moves").get<int>(),
                                          " but the engine has ", g.max_moves()));
    }
    const Json& moves = config_.at("moves");
    for (int uid = 0; uid < g.max_moves(); ++uid) {
      if (moves.at(uid).get<std::string>() != g.MoveString(uid)) {
        return Error("config",
                     absl::StrCat("move ", uid, " is \"", moves.at(uid).get<std::string>(),
                                  "\" but the engine calls it \"", g.MoveString(uid), "\""));
      }
    }
    return absl::OkStatus();
  }

  absl::Status ReplayGame(const Json& game, const std::vector<Json>& steps, const Json& end) {
    game_ = game.at("game").get<int>();
    step_ = -1;
    perms_.clear();
    if (colour_shuffled_) {
      for (const Json& p : game.at("color_permute")) {
        auto perm = ColorPermutation::Create(p.get<std::vector<int>>());
        if (!perm.ok() || perm->size() != env_->game().num_colors()) {
          return Error("color_permute", absl::StrCat(p.dump(), " is not a permutation of the ",
                                                     env_->game().num_colors(), " colours"));
        }
        perms_.push_back(*std::move(perm));
      }
      if (static_cast<int>(perms_.size()) != env_->NumPlayers()) {
        return Error("color_permute", "not one permutation per player");
      }
    }
    const int start = game.at("start_player").get<int>();
    if (from_seed_) {
      env_->Reset();
      if (env_->start_player() != start) {
        return Mismatch("start_player", start, env_->start_player());
      }
    } else {
      const std::vector<int> deals = end.at("deals").get<std::vector<int>>();
      if (auto s = env_->ResetWithDeals(start, deals); !s.ok()) return Error("deals", s.message());
    }
    // The engine's own Other-Play view (HanabiEnv's permutations) with the trace's permutations.
    if (colour_shuffled_) {
      if (auto s = env_->SetColorPermutations(perms_); !s.ok()) {
        return Error("color_permute", s.message());
      }
    }
    for (const Json& step : steps) {
      RETURN_IF_ERROR(ReplayStep(step));
    }
    step_ = -1;
    return CheckEnd(end);
  }

  long observations() const { return observations_; }
  long mapped_moves() const { return mapped_moves_; }
  bool colour_shuffled() const { return colour_shuffled_; }

 private:
  absl::Status Error(absl::string_view what, absl::string_view message) const {
    std::string where =
        absl::StrCat(file_, " [", from_seed_ ? "deals from seed" : "recorded deals", "]");
    if (game_ >= 0) absl::StrAppend(&where, " game ", game_);
    if (step_ >= 0) absl::StrAppend(&where, " step ", step_);
    return absl::FailedPreconditionError(absl::StrCat(where, ": ", what, ": ", message));
  }

  template <typename T, typename U>
  absl::Status Mismatch(absl::string_view what, const T& expected, const U& actual) const {
    return Error(what, absl::StrCat("expected ", expected, ", engine has ", actual));
  }

  absl::Status CheckObservations(const Json& obs_list, absl::string_view label) {
    std::vector<float> actual(obs_len_), unpacked(obs_len_);
    std::vector<uint64_t> packed(env_->PackedObservationWords());
    const EncodingLayout& layout = env_->encoder().layout();
    for (int p = 0; p < env_->NumPlayers(); ++p) {
      auto expected = DecodeObservation(obs_list.at(p).get<std::string>(), sad_, obs_len_);
      if (!expected.ok()) {
        return Error(absl::StrCat(label, " of observer ", p), expected.status().message());
      }
      env_->WriteObservation(p, absl::MakeSpan(actual));
      ++observations_;
      // The packed form (what episodes store) must expand to exactly the same floats.
      env_->WritePackedObservation(p, absl::MakeSpan(packed));
      env_->UnpackObservation(packed, absl::MakeSpan(unpacked));
      if (unpacked != actual) {
        const int i = static_cast<int>(
            std::mismatch(actual.begin(), actual.end(), unpacked.begin()).first - actual.begin());
        return Error(absl::StrCat(label, " of observer ", p),
                     absl::StrCat("packed form expands to ", unpacked[i], " at element ", i,
                                  " but the direct encoding has ", actual[i]));
      }
      for (int i = 0; i < obs_len_; ++i) {
        const float e = (*expected)[i];
        const bool same = sad_ ? std::fabs(e - actual[i]) <= 1e-6f : e == actual[i];
        if (!same) {
          return Error(absl::StrCat(label, " of observer ", p),
                       absl::StrCat("element ", i, " (section ",
                                    sad_ ? layout.SadSection(i) : layout.CanonicalSection(i),
                                    ") expected ", e, ", engine has ", actual[i]));
        }
      }
    }
    return absl::OkStatus();
  }

  absl::Status ReplayStep(const Json& step) {
    step_ = step.at("t").get<int>();
    const State& s = env_->state();
    if (step_ != env_->StepCount()) return Mismatch("step index", step_, env_->StepCount());
    const int player = step.at("player").get<int>();
    if (player != env_->CurrentPlayer()) return Mismatch("player", player, env_->CurrentPlayer());
    std::vector<int> legal;
    const uint64_t bits = s.LegalMoves();
    for (int uid = 0; uid < env_->game().max_moves(); ++uid) {
      if ((bits >> uid) & 1) legal.push_back(uid);
    }
    const std::vector<int> expected_legal = step.at("legal").get<std::vector<int>>();
    if (legal != expected_legal) {
      return Mismatch("legal moves", Json(expected_legal).dump(), Json(legal).dump());
    }
    RETURN_IF_ERROR(CheckObservations(step.at("obs"), "observation"));

    const int move = step.at("move").get<int>();
    const int greedy = sad_ ? step.at("greedy_move").get<int>() : move;
    if (colour_shuffled_) {
      // The acting player's moves in its own colour space (ColorPermutation's mapping).
      const Game& g = env_->game();
      const ColorPermutation& perm = perms_[player];
      std::vector<int> legal_perm;
      const uint64_t seen = env_->LegalActions(player);
      for (int uid = 0; uid < g.max_moves(); ++uid) {
        if ((seen >> uid) & 1) legal_perm.push_back(uid);
      }
      const std::vector<int> expected = step.at("legal_perm").get<std::vector<int>>();
      if (legal_perm != expected) {
        return Mismatch("legal moves in the player's colours", Json(expected).dump(),
                        Json(legal_perm).dump());
      }
      const int move_perm = step.at("move_perm").get<int>();
      if (FromPermutedMove(g, perm, move_perm) != move) {
        return Mismatch("move_perm decoded", move, FromPermutedMove(g, perm, move_perm));
      }
      const int greedy_perm = step.at("greedy_move_perm").get<int>();
      if (FromPermutedMove(g, perm, greedy_perm) != greedy) {
        return Mismatch("greedy_move_perm decoded", greedy, FromPermutedMove(g, perm, greedy_perm));
      }
      ++mapped_moves_;
    }
    const MoveRecord record = s.RecordFor(move);
    const bool hint =
        record.move.type == MoveType::kRevealColor || record.move.type == MoveType::kRevealRank;
    const int card = hint ? -1 : env_->game().CardIndex(record.color, record.rank);
    // The engine takes the acting player's moves in its own colours.
    const int taken = colour_shuffled_ ? step.at("move_perm").get<int>() : move;
    const int taken_greedy = colour_shuffled_ ? step.at("greedy_move_perm").get<int>() : greedy;
    if (auto st = env_->Step(taken, taken_greedy); !st.ok()) return Error("move", st.message());
    const int expected_card = step.at("card").get<int>();
    if (card != expected_card) return Mismatch("card", expected_card, card);
    if (step.at("scored").get<bool>() != record.scored) {
      return Mismatch("scored", step.at("scored").get<bool>(), record.scored);
    }
    const int dealt = step.at("dealt").get<int>();
    if (dealt != env_->last_dealt()) return Mismatch("dealt card", dealt, env_->last_dealt());
    const float reward = step.at("reward").get<float>();
    if (reward != env_->Reward()) return Mismatch("reward", reward, env_->Reward());
    return CheckCounters(step, "");
  }

  absl::Status CheckCounters(const Json& line, absl::string_view prefix) {
    const State& s = env_->state();
    const std::pair<const char*, int> counters[] = {{"score", env_->Score()},
                                                    {"info", s.InformationTokens()},
                                                    {"life", s.LifeTokens()},
                                                    {"deck", s.DeckSize()}};
    for (const auto& [key, actual] : counters) {
      const int expected = line.at(key).get<int>();
      if (expected != actual) return Mismatch(absl::StrCat(prefix, key), expected, actual);
    }
    if (line.contains("terminal") && line.at("terminal").get<bool>() != env_->Terminal()) {
      return Mismatch("terminal", line.at("terminal").get<bool>(), env_->Terminal());
    }
    return absl::OkStatus();
  }

  absl::Status CheckEnd(const Json& end) {
    const State& s = env_->state();
    if (end.at("steps").get<int>() != env_->StepCount()) {
      return Mismatch("end steps", end.at("steps").get<int>(), env_->StepCount());
    }
    if (!env_->Terminal()) return Error("end", "the trace's game ended but the engine's did not");
    if (end.at("status").get<std::string>() != StatusName(s.Status())) {
      return Mismatch("end status", end.at("status").get<std::string>(), StatusName(s.Status()));
    }
    RETURN_IF_ERROR(CheckCounters(end, "end "));
    std::vector<int> fireworks;
    for (int c = 0; c < env_->game().num_colors(); ++c) fireworks.push_back(s.Firework(c));
    if (end.at("fireworks").get<std::vector<int>>() != fireworks) {
      return Mismatch("fireworks", end.at("fireworks").dump(), Json(fireworks).dump());
    }
    if (end.at("deals").get<std::vector<int>>() != env_->deals()) {
      return Mismatch("deals", end.at("deals").dump(), Json(env_->deals()).dump());
    }
    return CheckObservations(end.at("final_obs"), "final observation");
  }

  std::string file_;
  const Json& config_;
  bool from_seed_;
  bool sad_ = false;
  // Other-Play traces (config "shuffle_color"): every player sees the game through a colour
  // permutation. The engine is given the game's permutations (HanabiEnv::SetColorPermutations)
  // and plays it as an actor would: its games are checked in real colours (moves, deals,
  // rewards, tokens, ends), every observation (direct and packed) in its observer's colours,
  // and each acting player's legal moves and moves in its own colours (legal_perm, move_perm,
  // greedy_move_perm), which the engine takes.
  bool colour_shuffled_ = false;
  std::vector<ColorPermutation> perms_;  // the game's, per player
  int obs_len_ = 0;
  int game_ = -1;
  int step_ = -1;
  long observations_ = 0;
  long mapped_moves_ = 0;
  std::unique_ptr<HanabiEnv> env_;
};

absl::StatusOr<ReplaySummary> Replay(const std::string& path) {
  ASSIGN_OR_RETURN(auto lines, ReadLines(path));
  if (lines.empty()) return absl::InvalidArgumentError(absl::StrCat(path, ": empty trace"));
  const Json config = Json::parse((lines)[0]);
  if (config.at("type") != "config") {
    return absl::InvalidArgumentError(absl::StrCat(path, ": the first line is not a config line"));
  }
  Replayer from_seed(path, config, /*from_seed=*/true);
  Replayer from_deals(path, config, /*from_seed=*/false);
  for (Replayer* r : {&from_seed, &from_deals}) {
    RETURN_IF_ERROR(r->Init());
  }
  ReplaySummary summary;
  Json game;
  std::vector<Json> steps;
  for (size_t i = 1; i < lines.size(); ++i) {
    Json line = Json::parse((lines)[i]);
    const std::string type = line.at("type").get<std::string>();
    if (type == "game") {
      game = std::move(line);
      steps.clear();
    } else if (type == "step") {
      steps.push_back(std::move(line));
    } else if (type == "end") {
      if (game.is_null()) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, " line ", i + 1, ": end without game"));
      }
      for (Replayer* r : {&from_seed, &from_deals}) {
        RETURN_IF_ERROR(r->ReplayGame(game, steps, line));
      }
      ++summary.games;
      summary.steps += static_cast<int>(steps.size());
      game = Json();
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat(path, " line ", i + 1, ": unknown line type '", type, "'"));
    }
  }
  if (!game.is_null()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": game ", game.value("game", -1),
                                                   " has no end line (truncated trace?)"));
  }
  if (summary.games == 0) return absl::InvalidArgumentError(absl::StrCat(path, ": no games"));
  summary.observations = from_seed.observations() + from_deals.observations();
  summary.colour_shuffled = from_seed.colour_shuffled();
  summary.mapped_moves = from_seed.mapped_moves() + from_deals.mapped_moves();
  return summary;
}

}  // namespace

absl::StatusOr<ReplaySummary> ReplayTraceFile(const std::string& path) {
  // nlohmann::json reports malformed input and missing or mistyped fields by exceptions.
  try {
    return Replay(path);
  } catch (const Json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": malformed trace: ", e.what()));
  }
}

absl::StatusOr<std::vector<std::string>> ListTraceFiles(const std::string& path) {
  return ListDataFiles(path, {".jsonl", ".jsonl.gz"}, "trace");
}

}  // namespace hanabi
