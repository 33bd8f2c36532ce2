#include "play/game_view.h"

#include <vector>

#include "nlohmann/json.hpp"

namespace hanabi::play {
namespace {

using Json = nlohmann::ordered_json;

// What `knowledge` leaves possible: colour letters and ranks from 1, "RG", "1245".
std::string Possible(const Game& game, const CardKnowledge& knowledge, bool colors) {
  std::string out;
  const int n = colors ? game.num_colors() : game.num_ranks();
  const uint8_t mask = colors ? knowledge.color_plausible : knowledge.rank_plausible;
  for (int i = 0; i < n; ++i) {
    if ((mask >> i) & 1) out.push_back(colors ? ColorChar(i) : RankChar(i));
  }
  return out;
}

Json HandJson(const PlayGame& game, int player) {
  const State& state = game.env().state();
  const Game& rules = state.game();
  const bool own = player == game.options().human_seat;
  Json cards = Json::array();
  for (int slot = 0; slot < state.HandCount(player); ++slot) {
    const CardKnowledge& k = state.Knowledge(player, slot);
    cards.push_back({
        // The person's own cards are never sent: the page cannot show what it does not have.
        {"card", own ? Json(nullptr) : Json(CardText(rules, state.Card(player, slot)))},
        {"hint_color", k.color >= 0 ? Json(std::string(1, ColorChar(k.color))) : Json(nullptr)},
        {"hint_rank", k.rank >= 0 ? Json(k.rank + 1) : Json(nullptr)},
        {"colors", Possible(rules, k, true)},
        {"ranks", Possible(rules, k, false)},
    });
  }
  return {{"player", player}, {"name", game.names()[player]}, {"cards", std::move(cards)}};
}

Json MovesJson(const PlayGame& game) {
  Json moves = Json::array();
  for (const PlayedMove& move : game.moves()) {
    Json q = Json::array();
    for (const WeighedMove& w : move.considered) q.push_back({{"text", w.text}, {"q", w.q}});
    moves.push_back({{"turn", move.turn},
                     {"player", move.player},
                     {"name", game.names()[move.player]},
                     {"text", move.text},
                     {"q", std::move(q)}});
  }
  return moves;
}

Json LegalJson(const PlayGame& game) {
  Json legal = Json::array();
  for (const WeighedMove& w : game.LegalMoves()) {
    const MoveType type = game.env().game().GetMove(w.uid).type;
    const char* kind = type == MoveType::kPlay      ? "play"
                       : type == MoveType::kDiscard ? "discard"
                                                    : "hint";
    legal.push_back({{"uid", w.uid}, {"kind", kind}, {"text", w.text}});
  }
  return legal;
}

}  // namespace

std::string GameViewJson(const PlayGame& game, const std::string& game_id,
                         const SavedFiles* saved) {
  const HanabiEnv& env = game.env();
  const State& state = env.state();
  const Game& rules = env.game();
  Json colors = Json::array(), color_names = Json::array(), fireworks = Json::array();
  for (int c = 0; c < rules.num_colors(); ++c) {
    colors.push_back(std::string(1, ColorChar(c)));
    color_names.push_back(ColorName(c));
    fireworks.push_back(state.Firework(c));
  }
  Json discards = Json::array();
  for (int i = 0; i < state.NumDiscards(); ++i) {
    discards.push_back(CardText(rules, state.DiscardedCard(i)));
  }
  Json hands = Json::array();
  for (int p = 0; p < env.NumPlayers(); ++p) hands.push_back(HandJson(game, p));
  Json saved_json = nullptr;
  if (saved != nullptr) {
    saved_json = {
        {"hanab_live", saved->hanab_live}, {"game", saved->game}, {"episode", saved->episode}};
  }
  const Json view = {
      {"game_id", game_id},
      {"seed", game.options().seed},
      {"players", env.NumPlayers()},
      {"you", game.options().human_seat},
      {"names", game.names()},
      {"turn", env.StepCount()},
      {"current_player", env.CurrentPlayer()},
      {"your_turn", game.your_turn()},
      {"finished", game.finished()},
      {"end", game.EndText()},
      {"score", env.Score()},
      {"max_score", env.MaxScore()},
      {"clues", state.InformationTokens()},
      {"max_clues", rules.max_information_tokens()},
      {"lives", state.LifeTokens()},
      {"max_lives", rules.max_life_tokens()},
      {"deck", state.DeckSize()},
      {"colors", std::move(colors)},
      {"color_names", std::move(color_names)},
      {"ranks", rules.num_ranks()},
      {"fireworks", std::move(fireworks)},
      {"discards", std::move(discards)},
      {"hands", std::move(hands)},
      {"moves", MovesJson(game)},
      {"legal", LegalJson(game)},
      {"saved", std::move(saved_json)},
  };
  return view.dump();
}

}  // namespace hanabi::play
