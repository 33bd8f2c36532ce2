#include "common/hanabi/hanabi_env.h"

#include <algorithm>
#include <array>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/hanabi/hle_random.h"

namespace hanabi {

absl::Status HanabiEnvOptions::Validate() const {
  RETURN_IF_ERROR(params.Validate());
  if (max_episode_length < 0) {
    return absl::InvalidArgumentError(absl::StrCat("max_episode_length is ", max_episode_length,
                                                   "; it must be >= 0 (0: no cut-off)"));
  }
  if (draws_after_deal < 0) return absl::InvalidArgumentError("draws_after_deal must be >= 0");
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<HanabiEnv>> HanabiEnv::Create(const HanabiEnvOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(auto game, Game::Create(options.params));
  return std::unique_ptr<HanabiEnv>(new HanabiEnv(options, std::move(game)));
}

HanabiEnv::HanabiEnv(const HanabiEnvOptions& options, std::shared_ptr<const Game> game)
    : options_(options),
      game_(std::move(game)),
      encoder_(game_.get()),
      rng_(game_->seed()),
      state_(game_.get(), 0) {
  deals_.reserve(kMaxDeckSize);
}

int HanabiEnv::ObservationSize() const {
  const EncodingLayout& l = encoder_.layout();
  switch (options_.observation) {
    case ObservationKind::kCanonical:
      return l.canonical_len;
    case ObservationKind::kBelief:
      return l.sad_no_greedy_len;
    case ObservationKind::kSad:
      return l.sad_len;
  }
  return 0;
}

int HanabiEnv::DealOne() {
  int card;
  if (scripted_) {
    card = scripted_deals_[deals_.size()];
    // ResetWithDeals and Step checked the list; a failure here is our own bug.
    (void)state_.DealCard(card);
  } else {
    card = state_.DealRandomCard(&rng_);
  }
  deals_.push_back(card);
  return card;
}

void HanabiEnv::StartEpisode(int start_player) {
  start_player_ = start_player;
  state_ = State(game_.get(), start_player);
  greedy_record_ = MoveRecord();
  reward_ = 0.0f;
  cut_off_ = false;
  last_dealt_ = -1;
  deals_.clear();
  if (scripted_) {
    while (state_.CardOwed()) DealOne();
    return;
  }
  state_.DealInitialHands(&rng_);
  for (int k = 0; k < options_.draws_after_deal; ++k) rng_();
  for (int p = 0; p < game_->num_players(); ++p) {
    for (int i = 0; i < game_->hand_size(); ++i) deals_.push_back(state_.Card(p, i));
  }
}

void HanabiEnv::Reset() {
  scripted_ = false;
  scripted_deals_.clear();
  // As HLE: the start player is drawn before the deal, from the same stream.
  StartEpisode(game_->random_start_player() ? SampleUniformInt(game_->num_players(), &rng_) : 0);
}

absl::Status HanabiEnv::ResetWithDeals(int start_player, absl::Span<const int> deals) {
  if (start_player < 0 || start_player >= game_->num_players()) {
    return absl::InvalidArgumentError(
        absl::StrCat("start player ", start_player, " is not a player of this game"));
  }
  const int initial = game_->num_players() * game_->hand_size();
  if (static_cast<int>(deals.size()) < initial) {
    return absl::InvalidArgumentError(
        absl::StrCat("deal list has ", deals.size(), " cards; the initial deal needs ", initial));
  }
  // Check the whole list against the deck before touching the state.
  std::array<int, kMaxCardTypes> left{};
  for (int card = 0; card < game_->num_card_types(); ++card) left[card] = game_->CardCopies(card);
  for (size_t i = 0; i < deals.size(); ++i) {
    const int card = deals[i];
    if (card < 0 || card >= game_->num_card_types() || left[card]-- == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("deal list entry ", i, " (card ", card, ") is not a card left in the deck"));
    }
  }
  scripted_deals_.assign(deals.begin(), deals.end());
  scripted_ = true;
  StartEpisode(start_player);
  return absl::OkStatus();
}

absl::Status HanabiEnv::Step(int action, int greedy_action) {
  if (Terminal()) return absl::InvalidArgumentError("the episode has ended; call Reset()");
  const uint64_t legal = state_.LegalMoves();
  const int num_moves = game_->max_moves();
  for (const int a : {action, greedy_action}) {
    if (a < 0 || a >= num_moves || !((legal >> a) & 1)) {
      return absl::InvalidArgumentError(absl::StrCat(
          a == action ? "action " : "greedy action ", a,
          a >= 0 && a < num_moves ? " " + game_->MoveString(a) : "", " is not legal for player ",
          state_.CurrentPlayer(), " at step ", state_.MoveCount()));
    }
  }
  const MoveType type = game_->GetMove(action).type;
  const bool draws =
      (type == MoveType::kPlay || type == MoveType::kDiscard) && state_.DeckSize() > 0;
  if (scripted_ && draws && deals_.size() >= scripted_deals_.size()) {
    return absl::InvalidArgumentError(absl::StrCat("the deal list ran out after ",
                                                   scripted_deals_.size(), " cards at step ",
                                                   state_.MoveCount()));
  }
  const MoveRecord record = state_.RecordFor(action);
  greedy_record_ = greedy_action == action ? record : state_.RecordFor(greedy_action);
  const int score_before = state_.Score();
  state_.Apply(record);
  last_dealt_ = state_.CardOwed() ? DealOne() : -1;
  reward_ = static_cast<float>(state_.Score() - score_before);
  if (!state_.IsTerminal() && options_.max_episode_length > 0 &&
      state_.MoveCount() >= options_.max_episode_length) {
    cut_off_ = true;
    reward_ -= static_cast<float>(state_.Score());
  }
  return absl::OkStatus();
}

uint64_t HanabiEnv::LegalActions(int player) const {
  const uint64_t noop = uint64_t{1} << game_->max_moves();
  if (Terminal() || player != state_.CurrentPlayer()) return noop;
  return state_.LegalMoves();
}

void HanabiEnv::WritePackedObservation(int player, absl::Span<uint64_t> out) const {
  encoder_.EncodePacked(state_, player, &greedy_record_, out);
}

void HanabiEnv::UnpackObservation(absl::Span<const uint64_t> packed, absl::Span<float> out) const {
  switch (options_.observation) {
    case ObservationKind::kCanonical:
      encoder_.UnpackCanonical(packed, out);
      return;
    case ObservationKind::kBelief:
      encoder_.UnpackSad(packed, /*with_greedy=*/false, out);
      return;
    case ObservationKind::kSad:
      encoder_.UnpackSad(packed, /*with_greedy=*/true, out);
      return;
  }
}

void HanabiEnv::WriteObservation(int player, absl::Span<float> out) const {
  switch (options_.observation) {
    case ObservationKind::kCanonical:
      encoder_.EncodeCanonical(state_, player, out);
      return;
    case ObservationKind::kBelief:
      encoder_.EncodeSad(state_, player, &greedy_record_, /*with_greedy=*/false, out);
      return;
    case ObservationKind::kSad:
      encoder_.EncodeSad(state_, player, &greedy_record_, /*with_greedy=*/true, out);
      return;
  }
}

void HanabiEnv::WriteAllObservations(absl::Span<float> out) const {
  if (options_.observation == ObservationKind::kCanonical) {
    Environment::WriteAllObservations(out);
    return;
  }
  encoder_.EncodeSadAll(state_, &greedy_record_, options_.observation == ObservationKind::kSad,
                        out);
}

void HanabiEnv::WriteAuxTargets(int player, absl::Span<float> out) const {
  encoder_.EncodeCardStatus(state_, player, out);
}

}  // namespace hanabi
