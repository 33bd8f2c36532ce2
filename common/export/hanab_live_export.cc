#include "common/export/hanab_live_export.h"

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "nlohmann/json.hpp"

namespace hanabi {
namespace {

using Json = nlohmann::ordered_json;  // keeps the fields in the order of hanab.live's example

// hanab.live's own constants (server/src/constants.go, packages/data/src/constants.ts).
constexpr int kHanabLiveRanks = 5;
constexpr int kHanabLiveClues = 8;
constexpr int kHanabLiveStrikes = 3;

// hanab.live's hand size without the oneExtraCard/oneLessCard options (HLE's default, too).
int HanabLiveHandSize(int players) { return players <= 3 ? 5 : players <= 5 ? 4 : 3; }

// Player names by HLE player, defaulted and checked.
absl::StatusOr<std::vector<std::string>> PlayerNames(absl::Span<const std::string> given,
                                                     int players) {
  std::vector<std::string> names;
  if (given.empty()) {
    for (int p = 0; p < players; ++p) names.push_back(absl::StrCat("Player ", p));
    return names;
  }
  if (static_cast<int>(given.size()) != players) {
    return absl::InvalidArgumentError(
        absl::StrCat(given.size(), " player names for a game of ", players, " players"));
  }
  for (size_t i = 0; i < given.size(); ++i) {
    if (given[i].empty()) return absl::InvalidArgumentError("a player name is empty");
    if (std::find(given.begin(), given.begin() + i, given[i]) != given.begin() + i) {
      return absl::InvalidArgumentError(
          absl::StrCat("player name \"", given[i], "\" appears twice"));
    }
  }
  return std::vector<std::string>(given.begin(), given.end());
}

Json ActionJson(const HanabLiveRecorder::Action& action) {
  Json out;
  out["type"] = static_cast<int>(action.type);
  out["target"] = action.target;
  // The server calls a play or discard with a value "nonsensical"; its example omits it.
  if (action.type != HanabLiveActionType::kPlay && action.type != HanabLiveActionType::kDiscard) {
    out["value"] = action.value;
  }
  return out;
}

}  // namespace

absl::StatusOr<HanabLiveVariant> HanabLiveVariantFor(const Game& game) {
  if (game.num_ranks() != kHanabLiveRanks) {
    return absl::InvalidArgumentError(absl::StrCat("hanab.live has no variant with ",
                                                   game.num_ranks(), " ranks; every suit has ",
                                                   kHanabLiveRanks));
  }
  HanabLiveVariant variant;
  switch (game.num_colors()) {
    case 5:
      variant.name = "No Variant";
      break;
    case 4:
      variant.name = "4 Suits";
      break;
    case 3:
      variant.name = "3 Suits";
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat("hanab.live has no variant with ",
                                                     game.num_colors(),
                                                     " colors; its plain variants have 3 to 6"));
  }
  if (game.max_information_tokens() != kHanabLiveClues) {
    return absl::InvalidArgumentError(
        absl::StrCat("hanab.live games have ", kHanabLiveClues, " clue tokens; this game has ",
                     game.max_information_tokens(), " information tokens"));
  }
  if (game.max_life_tokens() != kHanabLiveStrikes) {
    return absl::InvalidArgumentError(absl::StrCat("hanab.live games end at ", kHanabLiveStrikes,
                                                   " strikes; this game has ",
                                                   game.max_life_tokens(), " life tokens"));
  }
  const int standard = HanabLiveHandSize(game.num_players());
  const int hand = game.hand_size();
  if (hand == standard + 1) {
    variant.one_extra_card = true;
  } else if (hand == standard - 1) {
    variant.one_less_card = true;
  } else if (hand != standard) {
    return absl::InvalidArgumentError(
        absl::StrCat("hanab.live deals ", standard - 1, " to ", standard + 1, " cards to each of ",
                     game.num_players(), " players; this game deals ", hand));
  }
  return variant;
}

absl::Status HanabLiveRecorder::Begin(const HanabiEnv& env) {
  begun_ = false;
  ASSIGN_OR_RETURN(auto variant, HanabLiveVariantFor(env.game()));
  if (env.StepCount() != 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "Begin needs an environment just reset; it has taken ", env.StepCount(), " steps"));
  }
  variant_ = std::move(variant);
  game_ = &env.game();
  num_players_ = env.game().num_players();
  hand_size_ = env.game().hand_size();
  start_player_ = env.start_player();
  moves_ = 0;
  actions_.clear();
  // hanab.live deals its player 0 (our start player) first, a whole hand at a time.
  for (int p = 0; p < num_players_; ++p) {
    hand_orders_[p].clear();
    for (int slot = 0; slot < hand_size_; ++slot) {
      hand_orders_[p].push_back(JsonPlayer(p) * hand_size_ + slot);
    }
  }
  next_order_ = num_players_ * hand_size_;
  begun_ = true;
  return absl::OkStatus();
}

absl::Status HanabLiveRecorder::CheckInStep(const HanabiEnv& env) const {
  if (!begun_) return absl::FailedPreconditionError("Begin has not succeeded");
  if (&env.game() != game_) {
    return absl::FailedPreconditionError("the environment is not the one Begin recorded");
  }
  if (env.StepCount() != moves_) {
    return absl::FailedPreconditionError(absl::StrCat("the environment has taken ", env.StepCount(),
                                                      " steps but ", moves_,
                                                      " moves were recorded"));
  }
  return absl::OkStatus();
}

absl::Status HanabLiveRecorder::RecordMove(const HanabiEnv& env, int action) {
  RETURN_IF_ERROR(CheckInStep(env));
  if (env.Terminal()) return absl::InvalidArgumentError("the episode has ended");
  const State& state = env.state();
  const int player = state.CurrentPlayer();
  if (!state.MoveIsLegal(action)) {
    return absl::InvalidArgumentError(
        absl::StrCat("action ", action, " is not legal for player ", player));
  }
  const Move& move = env.game().GetMove(action);
  const int target = (player + move.target_offset) % num_players_;
  switch (move.type) {
    case MoveType::kPlay:
    case MoveType::kDiscard: {
      std::vector<int>& hand = hand_orders_[player];
      actions_.push_back({move.type == MoveType::kPlay ? HanabLiveActionType::kPlay
                                                       : HanabLiveActionType::kDiscard,
                          hand[move.card_index]});
      // As HLE's hands: the slots after the card move down and the new card goes last.
      hand.erase(hand.begin() + move.card_index);
      if (state.DeckSize() > 0) hand.push_back(next_order_++);
      break;
    }
    case MoveType::kRevealColor:
      actions_.push_back({HanabLiveActionType::kColorClue, JsonPlayer(target), move.color});
      break;
    case MoveType::kRevealRank:
      actions_.push_back({HanabLiveActionType::kRankClue, JsonPlayer(target), move.rank + 1});
      break;
  }
  ++moves_;
  return absl::OkStatus();
}

std::vector<int> HanabLiveRecorder::DeckInDrawOrder(const HanabiEnv& env) const {
  const Game& game = env.game();
  const std::vector<int>& deals = env.deals();  // HLE's initial deal is by HLE player
  std::vector<int> deck;
  deck.reserve(game.max_deck_size());
  for (int j = 0; j < num_players_; ++j) {
    const int p = (start_player_ + j) % num_players_;
    deck.insert(deck.end(), deals.begin() + p * hand_size_, deals.begin() + (p + 1) * hand_size_);
  }
  deck.insert(deck.end(), deals.begin() + num_players_ * hand_size_, deals.end());
  for (int card = 0; card < game.num_card_types(); ++card) {
    deck.insert(deck.end(), env.state().DeckCount(card), card);
  }
  return deck;
}

absl::StatusOr<std::string> HanabLiveRecorder::Finish(const HanabiEnv& env,
                                                      absl::Span<const std::string> player_names,
                                                      absl::string_view seed) const {
  RETURN_IF_ERROR(CheckInStep(env));
  if (static_cast<int>(env.deals().size()) != next_order_) {
    return absl::FailedPreconditionError(absl::StrCat("the environment has dealt ",
                                                      env.deals().size(), " cards but ",
                                                      next_order_, " were recorded"));
  }
  ASSIGN_OR_RETURN(auto names, PlayerNames(player_names, num_players_));

  Json game;
  game["players"] = Json::array();
  for (int j = 0; j < num_players_; ++j) {
    game["players"].push_back((names)[(start_player_ + j) % num_players_]);
  }
  game["deck"] = Json::array();
  for (const int card : DeckInDrawOrder(env)) {
    game["deck"].push_back(
        {{"suitIndex", env.game().CardColor(card)}, {"rank", env.game().CardRank(card) + 1}});
  }
  game["actions"] = Json::array();
  for (const Action& action : actions_) game["actions"].push_back(ActionJson(action));
  if (!env.state().IsTerminal()) {
    game["actions"].push_back(
        ActionJson({HanabLiveActionType::kEnd, JsonPlayer(env.CurrentPlayer()),
                    kHanabLiveTerminatedByPlayer}));
  }
  game["options"] = {{"variant", variant_.name}};
  if (variant_.one_extra_card) game["options"]["oneExtraCard"] = true;
  if (variant_.one_less_card) game["options"]["oneLessCard"] = true;
  if (!seed.empty()) game["seed"] = std::string(seed);
  // nlohmann::json reports strings that are not UTF-8 by an exception.
  try {
    return game.dump(2, ' ', /*ensure_ascii=*/false, Json::error_handler_t::strict);
  } catch (const Json::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("a player name or the seed is not UTF-8: ", e.what()));
  }
}

absl::Status WriteHanabLiveGame(const std::string& path, const std::string& json) {
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (f == nullptr) {
    return absl::InternalError(absl::StrCat("cannot write ", tmp, ": ", std::strerror(errno)));
  }
  const bool written =
      std::fwrite(json.data(), 1, json.size(), f) == json.size() && std::fputc('\n', f) != EOF;
  const bool closed = std::fclose(f) == 0;
  if (!written || !closed || std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int error = errno;
    std::remove(tmp.c_str());
    return absl::InternalError(
        absl::StrCat("cannot write the hanab.live game ", path, ": ", std::strerror(error)));
  }
  return absl::OkStatus();
}

}  // namespace hanabi
