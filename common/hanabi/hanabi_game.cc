#include "common/hanabi/hanabi_game.h"

#include <random>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"

namespace hanabi {
namespace {

absl::Status CheckRange(absl::string_view field, int64_t value, int64_t lo, int64_t hi) {
  if (value < lo || value > hi) {
    return absl::InvalidArgumentError(absl::StrCat("game parameter '", field, "' is ", value,
                                                   "; it must be in [", lo, ", ", hi, "]"));
  }
  return absl::OkStatus();
}

int DeckSize(int colors, int ranks) {
  // Per color: 3 copies of rank 0, 1 of the top rank, 2 of each rank between.
  const int per_color = ranks == 1 ? 3 : 3 + 1 + 2 * (ranks - 2);
  return colors * per_color;
}

}  // namespace

char ColorChar(int color) { return color >= 0 && color < kMaxColors ? "RYGWB"[color] : 'X'; }
char RankChar(int rank) { return rank >= 0 && rank < kMaxRanks ? "12345"[rank] : 'X'; }

int GameParameters::EffectiveHandSize() const {
  if (hand_size > 0) return hand_size;
  return players < 4 ? 5 : 4;
}

absl::Status GameParameters::Validate() const {
  RETURN_IF_ERROR(CheckRange("players", players, kMinPlayers, kMaxPlayers));
  RETURN_IF_ERROR(CheckRange("colors", colors, 1, kMaxColors));
  RETURN_IF_ERROR(CheckRange("ranks", ranks, 1, kMaxRanks));
  if (hand_size != 0) {
    RETURN_IF_ERROR(CheckRange("hand_size", hand_size, 1, kMaxHandSize));
  }
  if (auto s = CheckRange("max_information_tokens", max_information_tokens, 1, 64); !s.ok()) {
    return s;
  }
  RETURN_IF_ERROR(CheckRange("max_life_tokens", max_life_tokens, 1, 64));
  RETURN_IF_ERROR(CheckRange("seed", seed, -1, 0xffffffffLL));
  const int deck = DeckSize(colors, ranks);
  if (players * EffectiveHandSize() > deck) {
    return absl::InvalidArgumentError(
        absl::StrCat("game parameters 'players' (", players, ") x 'hand_size' (",
                     EffectiveHandSize(), ") need more cards than the deck of ", colors,
                     " colors x ", ranks, " ranks holds (", deck, ")"));
  }
  return absl::OkStatus();
}

absl::StatusOr<GameParameters> GameParameters::FromPreset(absl::string_view name, int players) {
  GameParameters p;
  p.players = players;
  const std::string lower = absl::AsciiStrToLower(name);
  if (lower == "hanabi-full" || lower == "hanabi-full-cardknowledge") {
    // HLE's defaults.
  } else if (lower == "hanabi-small") {
    p.colors = 2;
    p.hand_size = 2;
    p.max_information_tokens = 3;
    p.max_life_tokens = 1;
  } else if (lower == "hanabi-very-small") {
    p.colors = 1;
    p.hand_size = 2;
    p.max_information_tokens = 3;
    p.max_life_tokens = 1;
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown Hanabi preset '", name,
                     "'; known presets: Hanabi-Full, Hanabi-Small, Hanabi-Very-Small"));
  }
  RETURN_IF_ERROR(p.Validate());
  return p;
}

absl::StatusOr<GameParameters> GameParameters::FromMap(
    const std::map<std::string, std::string>& params) {
  GameParameters p;
  for (const auto& [key, value] : params) {
    int64_t v = 0;
    if (key == "random_start_player") {
      const std::string lower = absl::AsciiStrToLower(value);
      if (lower != "true" && lower != "false" && lower != "1" && lower != "0") {
        return absl::InvalidArgumentError(absl::StrCat("game parameter 'random_start_player' is '",
                                                       value, "'; expected true or false"));
      }
      p.random_start_player = lower == "true" || lower == "1";
      continue;
    }
    if (!absl::SimpleAtoi(value, &v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("game parameter '", key, "' is '", value, "'; expected an integer"));
    }
    if (key == "players") {
      p.players = static_cast<int>(v);
    } else if (key == "colors") {
      p.colors = static_cast<int>(v);
    } else if (key == "ranks") {
      p.ranks = static_cast<int>(v);
    } else if (key == "hand_size") {
      p.hand_size = static_cast<int>(v);
    } else if (key == "max_information_tokens") {
      p.max_information_tokens = static_cast<int>(v);
    } else if (key == "max_life_tokens") {
      p.max_life_tokens = static_cast<int>(v);
    } else if (key == "seed") {
      p.seed = v;
    } else if (key == "observation_type") {
      if (v != 1) {
        return absl::InvalidArgumentError(
            absl::StrCat("game parameter 'observation_type' is ", v,
                         "; only 1 (card knowledge, HLE's default) is supported"));
      }
    } else {
      return absl::InvalidArgumentError(absl::StrCat("unknown game parameter '", key, "'"));
    }
  }
  RETURN_IF_ERROR(p.Validate());
  return p;
}

absl::StatusOr<std::shared_ptr<const Game>> Game::Create(const GameParameters& params) {
  RETURN_IF_ERROR(params.Validate());
  return std::shared_ptr<const Game>(new Game(params));
}

Game::Game(const GameParameters& params)
    : params_(params),
      hand_size_(params.EffectiveHandSize()),
      seed_(params.seed == -1 ? std::random_device()() : static_cast<uint32_t>(params.seed)),
      max_moves_(2 * hand_size_ + (params.players - 1) * (params.colors + params.ranks)) {
  const int colors = params.colors;
  const int ranks = params.ranks;
  for (int card = 0; card < colors * ranks; ++card) {
    const int rank = card % ranks;
    card_color_[card] = static_cast<uint8_t>(card / ranks);
    card_rank_[card] = static_cast<uint8_t>(rank);
    // HLE tests rank 0 first, so a one-rank game has three copies of each card.
    card_copies_[card] = rank == 0 ? 3 : (rank == ranks - 1 ? 1 : 2);
    max_deck_size_ += card_copies_[card];
  }
  for (int uid = 0; uid < max_moves_; ++uid) {
    Move m;
    std::string s;
    const int h = hand_size_;
    const int color_hints = (params.players - 1) * colors;
    if (uid < h) {
      m.type = MoveType::kDiscard;
      m.card_index = static_cast<int8_t>(uid);
      s = absl::StrCat("(Discard ", uid, ")");
    } else if (uid < 2 * h) {
      m.type = MoveType::kPlay;
      m.card_index = static_cast<int8_t>(uid - h);
      s = absl::StrCat("(Play ", uid - h, ")");
    } else if (uid < 2 * h + color_hints) {
      m.type = MoveType::kRevealColor;
      m.target_offset = static_cast<int8_t>(1 + (uid - 2 * h) / colors);
      m.color = static_cast<int8_t>((uid - 2 * h) % colors);
      s = absl::StrCat("(Reveal player +", m.target_offset, " color ",
                       std::string(1, ColorChar(m.color)), ")");
    } else {
      const int i = uid - 2 * h - color_hints;
      m.type = MoveType::kRevealRank;
      m.target_offset = static_cast<int8_t>(1 + i / ranks);
      m.rank = static_cast<int8_t>(i % ranks);
      s = absl::StrCat("(Reveal player +", m.target_offset, " rank ",
                       std::string(1, RankChar(m.rank)), ")");
    }
    moves_.push_back(m);
    move_strings_.push_back(std::move(s));
  }
  for (uint32_t cm = 0; cm < (1u << colors); ++cm) {
    for (uint32_t rm = 0; rm < (1u << ranks); ++rm) {
      uint32_t bits = 0;
      for (int c = 0; c < colors; ++c) {
        if (cm & (1u << c)) bits |= rm << (c * ranks);
      }
      plausibility_[cm][rm] = bits;
    }
  }
}

int Game::MoveUid(const Move& move) const {
  const int h = hand_size_;
  switch (move.type) {
    case MoveType::kDiscard:
      return move.card_index;
    case MoveType::kPlay:
      return h + move.card_index;
    case MoveType::kRevealColor:
      return 2 * h + (move.target_offset - 1) * params_.colors + move.color;
    case MoveType::kRevealRank:
      return 2 * h + (params_.players - 1) * params_.colors +
             (move.target_offset - 1) * params_.ranks + move.rank;
  }
  return -1;
}

}  // namespace hanabi
