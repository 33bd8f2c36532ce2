#include "common/hanabi/hanabi_state.h"

#include "absl/strings/str_cat.h"
#include "common/hanabi/hle_random.h"

namespace hanabi {

State::State(const Game* game, int start_player)
    : game_(game),
      cur_player_(static_cast<int8_t>(start_player)),
      information_(static_cast<uint8_t>(game->max_information_tokens())),
      life_(static_cast<uint8_t>(game->max_life_tokens())),
      deck_size_(static_cast<uint8_t>(game->max_deck_size())),
      turns_to_play_(static_cast<int8_t>(game->num_players())) {
  for (int card = 0; card < game->num_card_types(); ++card) {
    deck_count_[card] = static_cast<uint8_t>(game->CardCopies(card));
  }
}

void State::UpdateStatusAndLegalMoves() {
  if (life_ < 1) {
    status_ = EndStatus::kOutOfLifeTokens;
  } else if (fireworks_sum_ >= game_->max_score()) {
    status_ = EndStatus::kCompletedFireworks;
  } else if (turns_to_play_ <= 0) {
    status_ = EndStatus::kOutOfCards;
  } else {
    status_ = EndStatus::kNotFinished;
  }
  legal_ = 0;
  if (!initial_deal_done_ || CardOwed() || IsTerminal()) return;
  const int h = game_->hand_size();
  const int p = cur_player_;
  const uint64_t slots = (uint64_t{1} << hand_count_[p]) - 1;
  legal_ = slots << h;                                                  // play
  if (information_ < game_->max_information_tokens()) legal_ |= slots;  // discard
  if (information_ > 0) {
    const int players = game_->num_players();
    const int colors = game_->num_colors();
    const int ranks = game_->num_ranks();
    const int rank_base = 2 * h + (players - 1) * colors;
    for (int offset = 1; offset < players; ++offset) {
      const int target = (p + offset) % players;
      legal_ |= uint64_t{hand_colors_[target]} << (2 * h + (offset - 1) * colors);
      legal_ |= uint64_t{hand_ranks_[target]} << (rank_base + (offset - 1) * ranks);
    }
  }
}

void State::UpdateHandMasks(int player) {
  uint8_t colors = 0;
  uint8_t ranks = 0;
  for (int i = 0; i < hand_count_[player]; ++i) {
    const int card = cards_[player][i];
    colors |= static_cast<uint8_t>(1u << game_->CardColor(card));
    ranks |= static_cast<uint8_t>(1u << game_->CardRank(card));
  }
  hand_colors_[player] = colors;
  hand_ranks_[player] = ranks;
}

int State::PlayerToDeal() const {
  if (deck_size_ == 0) return -1;
  if (!initial_deal_done_) {
    for (int p = 0; p < game_->num_players(); ++p) {
      if (hand_count_[p] < game_->hand_size()) return p;
    }
    return -1;
  }
  return deal_to_;
}

void State::AddToHand(int player, int card) {
  const int slot = hand_count_[player]++;
  cards_[player][slot] = static_cast<uint8_t>(card);
  CardKnowledge& k = knowledge_[player][slot];
  k.color_plausible = static_cast<uint8_t>((1u << game_->num_colors()) - 1);
  k.rank_plausible = static_cast<uint8_t>((1u << game_->num_ranks()) - 1);
  k.color = -1;
  k.rank = -1;
  --deck_count_[card];
  --deck_size_;
  deal_to_ = -1;
  hand_colors_[player] |= static_cast<uint8_t>(1u << game_->CardColor(card));
  hand_ranks_[player] |= static_cast<uint8_t>(1u << game_->CardRank(card));
  if (!initial_deal_done_) {
    bool all_full = true;
    for (int p = 0; p < game_->num_players(); ++p) {
      all_full = all_full && hand_count_[p] == game_->hand_size();
    }
    initial_deal_done_ = all_full;
    if (!all_full) return;  // nothing is legal before the hands are dealt
  }
  UpdateStatusAndLegalMoves();
}

absl::Status State::DealCard(int card) {
  const int player = PlayerToDeal();
  if (player < 0) return absl::InvalidArgumentError("no card is owed to any player");
  if (card < 0 || card >= game_->num_card_types() || deck_count_[card] == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("card ", card, " cannot be dealt: it is not left in the deck"));
  }
  AddToHand(player, card);
  return absl::OkStatus();
}

int State::DealRandomCard(Mt19937* rng) {
  const int card = SampleCardType(deck_count_.data(), game_->num_card_types(), deck_size_, rng);
  AddToHand(PlayerToDeal(), card);
  return card;
}

void State::DealInitialHands(Mt19937* rng) {
  const int h = game_->hand_size();
  const int types = game_->num_card_types();
  const CardKnowledge fresh{static_cast<uint8_t>((1u << game_->num_colors()) - 1),
                            static_cast<uint8_t>((1u << game_->num_ranks()) - 1), -1, -1};
  for (int p = 0; p < game_->num_players(); ++p) {
    for (int i = 0; i < h; ++i) {
      const int card = SampleCardType(deck_count_.data(), types, deck_size_, rng);
      cards_[p][i] = static_cast<uint8_t>(card);
      knowledge_[p][i] = fresh;
      --deck_count_[card];
      --deck_size_;
    }
    hand_count_[p] = static_cast<uint8_t>(h);
    UpdateHandMasks(p);
  }
  initial_deal_done_ = true;
  UpdateStatusAndLegalMoves();
}

void State::RemoveFromHand(int player, int slot) {
  const int n = hand_count_[player];
  for (int i = slot; i + 1 < n; ++i) {
    cards_[player][i] = cards_[player][i + 1];
    knowledge_[player][i] = knowledge_[player][i + 1];
  }
  hand_count_[player] = static_cast<uint8_t>(n - 1);
  UpdateHandMasks(player);
}

MoveRecord State::RecordFor(int uid) const {
  MoveRecord r;
  r.move = game_->GetMove(uid);
  r.player = cur_player_;
  const Move& m = r.move;
  switch (m.type) {
    case MoveType::kDiscard:
    case MoveType::kPlay: {
      const int card = cards_[cur_player_][m.card_index];
      r.color = static_cast<int8_t>(game_->CardColor(card));
      r.rank = static_cast<int8_t>(game_->CardRank(card));
      const bool below_max = information_ < game_->max_information_tokens();
      if (m.type == MoveType::kDiscard) {
        r.information_token = below_max;
      } else {
        r.scored = fireworks_[r.color] == r.rank;
        r.information_token = r.scored && r.rank == game_->num_ranks() - 1 && below_max;
      }
      break;
    }
    case MoveType::kRevealColor:
    case MoveType::kRevealRank: {
      const int target = (cur_player_ + m.target_offset) % game_->num_players();
      for (int i = 0; i < hand_count_[target]; ++i) {
        const int card = cards_[target][i];
        const bool match = m.type == MoveType::kRevealColor ? game_->CardColor(card) == m.color
                                                            : game_->CardRank(card) == m.rank;
        if (match) r.reveal_bitmask |= static_cast<uint8_t>(1u << i);
      }
      break;
    }
  }
  return r;
}

absl::Status State::ApplyMove(int uid) {
  if (!MoveIsLegal(uid)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "move ", uid, uid >= 0 && uid < game_->max_moves() ? " " + game_->MoveString(uid) : "",
        " is not legal for player ", cur_player_, " now"));
  }
  Apply(RecordFor(uid));
  return absl::OkStatus();
}

void State::Apply(const MoveRecord& r) {
  // As HLE: a move made with the deck already empty uses up one of the final turns.
  if (deck_size_ == 0) --turns_to_play_;
  const int p = cur_player_;
  const Move& m = r.move;
  switch (m.type) {
    case MoveType::kDiscard: {
      if (r.information_token) ++information_;
      const int card = cards_[p][m.card_index];
      discard_pile_[num_discards_++] = static_cast<uint8_t>(card);
      ++discard_count_[card];
      RemoveFromHand(p, m.card_index);
      deal_to_ = static_cast<int8_t>(p);
      break;
    }
    case MoveType::kPlay: {
      const int card = cards_[p][m.card_index];
      if (r.scored) {
        ++fireworks_[r.color];
        ++fireworks_sum_;
        if (r.information_token) ++information_;
      } else {
        --life_;
        discard_pile_[num_discards_++] = static_cast<uint8_t>(card);
        ++discard_count_[card];
      }
      RemoveFromHand(p, m.card_index);
      deal_to_ = static_cast<int8_t>(p);
      break;
    }
    case MoveType::kRevealColor:
    case MoveType::kRevealRank: {
      --information_;
      const int target = (p + m.target_offset) % game_->num_players();
      for (int i = 0; i < hand_count_[target]; ++i) {
        CardKnowledge& k = knowledge_[target][i];
        const bool match = (r.reveal_bitmask >> i) & 1;
        if (m.type == MoveType::kRevealColor) {
          if (match) {
            k.color = m.color;
            k.color_plausible = static_cast<uint8_t>(1u << m.color);
          } else {
            k.color_plausible &= static_cast<uint8_t>(~(1u << m.color));
          }
        } else if (match) {
          k.rank = m.rank;
          k.rank_plausible = static_cast<uint8_t>(1u << m.rank);
        } else {
          k.rank_plausible &= static_cast<uint8_t>(~(1u << m.rank));
        }
      }
      break;
    }
  }
  last_move_ = r;
  ++move_count_;
  cur_player_ = static_cast<int8_t>((p + 1) % game_->num_players());
  UpdateStatusAndLegalMoves();  // while a card is owed only the status changes
}

namespace {

std::string CardString(const Game& game, int card) {
  return {ColorChar(game.CardColor(card)), RankChar(game.CardRank(card))};
}

}  // namespace

std::string State::ToString() const {
  const Game& g = *game_;
  std::string out =
      absl::StrCat("Life tokens: ", life_, "\nInfo tokens: ", information_, "\nFireworks: ");
  for (int c = 0; c < g.num_colors(); ++c) {
    absl::StrAppend(&out, std::string(1, ColorChar(c)), fireworks_[c], " ");
  }
  out += "\nHands:\n";
  // HLE marks the current player; while a card is owed that is the chance player (nobody).
  const int marked = CardOwed() ? -1 : cur_player_;
  for (int p = 0; p < g.num_players(); ++p) {
    if (p > 0) out += "-----\n";
    if (p == marked) out += "Cur player\n";
    for (int i = 0; i < hand_count_[p]; ++i) {
      const CardKnowledge& k = knowledge_[p][i];
      out += CardString(g, cards_[p][i]);
      out += " || ";
      out += k.color >= 0 ? ColorChar(k.color) : 'X';
      out += k.rank >= 0 ? RankChar(k.rank) : 'X';
      out += '|';
      for (int c = 0; c < g.num_colors(); ++c) {
        if ((k.color_plausible >> c) & 1) out += ColorChar(c);
      }
      for (int r = 0; r < g.num_ranks(); ++r) {
        if ((k.rank_plausible >> r) & 1) out += RankChar(r);
      }
      out += '\n';
    }
  }
  absl::StrAppend(&out, "Deck size: ", deck_size_, "\nDiscards:");
  for (int i = 0; i < num_discards_; ++i)
    absl::StrAppend(&out, " ", CardString(g, discard_pile_[i]));
  return out;
}

}  // namespace hanabi
