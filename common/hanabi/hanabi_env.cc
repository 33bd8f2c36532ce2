#include "common/hanabi/hanabi_env.h"

#include <algorithm>
#include <array>
#include <numeric>
#include <utility>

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
      // Any fixed map of the seed would do; this one keeps the two streams apart.
      color_rng_(game_->seed() * 2654435761u + 0x9e3779b9u),
      perms_(game_->num_players(), ColorPermutation::Identity(game_->num_colors())),
      observation_index_(game_->num_players()),
      packed_index_(game_->num_players()),
      state_(game_.get(), 0) {
  deals_.reserve(kMaxDeckSize);
}

void HanabiEnv::DrawColorPermutations() {
  const int players = game_->num_players(), colors = game_->num_colors();
  std::vector<ColorPermutation> perms;
  for (int p = 0; p < players; ++p) {
    std::vector<int> perm(colors);
    std::iota(perm.begin(), perm.end(), 0);
    for (int i = colors - 1; i > 0; --i) {  // Fisher-Yates
      std::swap(perm[i], perm[SampleUniformInt(i + 1, &color_rng_)]);
    }
    perms.push_back(*ColorPermutation::Create(std::move(perm)));
  }
  perms[SampleUniformInt(players, &color_rng_)] = ColorPermutation::Identity(colors);
  (void)SetColorPermutations(std::move(perms));  // valid by construction
}

absl::Status HanabiEnv::SetColorPermutations(std::vector<ColorPermutation> perms) {
  const int players = game_->num_players(), colors = game_->num_colors();
  if (static_cast<int>(perms.size()) != players) {
    return absl::InvalidArgumentError(
        absl::StrCat(perms.size(), " colour permutations for ", players, " players"));
  }
  for (int p = 0; p < players; ++p) {
    if (perms[p].size() != colors) {
      return absl::InvalidArgumentError(absl::StrCat("player ", p, "'s colour permutation has ",
                                                     perms[p].size(), " colours; the game has ",
                                                     colors));
    }
  }
  perms_ = std::move(perms);
  permuted_ = false;
  const EncodingLayout& l = encoder_.layout();
  for (int p = 0; p < players; ++p) {
    observation_index_[p].clear();
    packed_index_[p].clear();
    if (perms_[p].is_identity()) continue;
    permuted_ = true;
    std::vector<int> sad = SadObservationIndex(*game_, perms_[p]);
    // The packed bits are the canonical encoding's (the SAD vector without its own-hand slot
    // in front and its greedy block behind) and then the greedy block's.
    std::vector<int>& packed = packed_index_[p];
    packed.resize(l.packed_bits);
    const int shift = l.sad_own_hand_len, greedy_len = l.sad_len - l.sad_no_greedy_len;
    for (int j = 0; j < l.canonical_len; ++j) packed[j] = sad[j + shift] - shift;
    for (int k = 0; k < greedy_len; ++k) {
      packed[l.canonical_len + k] =
          sad[l.sad_no_greedy_len + k] - l.sad_no_greedy_len + l.canonical_len;
    }
    switch (options_.observation) {
      case ObservationKind::kCanonical:
        observation_index_[p].assign(packed.begin(), packed.begin() + l.canonical_len);
        break;
      case ObservationKind::kBelief:
        sad.resize(l.sad_no_greedy_len);  // the greedy block is last: the rest stays inside
        observation_index_[p] = std::move(sad);
        break;
      case ObservationKind::kSad:
        observation_index_[p] = std::move(sad);
        break;
    }
  }
  return absl::OkStatus();
}

void HanabiEnv::ToPlayerView(int p, absl::Span<float> out) const {
  const std::vector<int>& index = observation_index_[p];
  if (index.empty()) return;
  view_scratch_.assign(out.begin(), out.end());
  PermuteObservation(index, view_scratch_, out);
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
  } else {
    state_.DealInitialHands(&rng_);
    for (int k = 0; k < options_.draws_after_deal; ++k) rng_();
    for (int p = 0; p < game_->num_players(); ++p) {
      for (int i = 0; i < game_->hand_size(); ++i) deals_.push_back(state_.Card(p, i));
    }
  }
  if (options_.shuffle_color) {
    DrawColorPermutations();
  } else if (permuted_) {
    (void)SetColorPermutations(std::vector<ColorPermutation>(
        game_->num_players(), ColorPermutation::Identity(game_->num_colors())));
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

absl::Status HanabiEnv::Step(int player_action, int player_greedy_action) {
  if (Terminal()) return absl::InvalidArgumentError("the episode has ended; call Reset()");
  // From the acting player's colours into the real ones (the same uid without permutations).
  const ColorPermutation& perm = perms_[state_.CurrentPlayer()];
  const int action = FromPermutedMove(*game_, perm, player_action);
  const int greedy_action = FromPermutedMove(*game_, perm, player_greedy_action);
  const uint64_t legal = state_.LegalMoves();
  const int num_moves = game_->max_moves();
  for (const int a : {action, greedy_action}) {
    if (a < 0 || a >= num_moves || !((legal >> a) & 1)) {
      const int given = a == action ? player_action : player_greedy_action;
      return absl::InvalidArgumentError(absl::StrCat(
          a == action ? "action " : "greedy action ", given,
          given >= 0 && given < num_moves ? " " + game_->MoveString(given) : "",
          perm.is_identity() ? "" : " (in the player's colours)", " is not legal for player ",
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
  return ToPermutedMask(*game_, perms_[player], state_.LegalMoves());
}

void HanabiEnv::WritePackedObservation(int player, absl::Span<uint64_t> out) const {
  const std::vector<int>& index = packed_index_[player];
  if (index.empty()) {
    encoder_.EncodePacked(state_, player, &greedy_record_, out);
    return;
  }
  std::array<uint64_t, kMaxPackedWords> real{};
  encoder_.EncodePacked(state_, player, &greedy_record_, absl::MakeSpan(real.data(), out.size()));
  std::fill(out.begin(), out.end(), 0);
  for (size_t w = 0; w < out.size(); ++w) {  // only the set bits: most are 0
    for (uint64_t bits = real[w]; bits != 0; bits &= bits - 1) {
      const int to = index[w * 64 + __builtin_ctzll(bits)];
      out[to / 64] |= uint64_t{1} << (to % 64);
    }
  }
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
      break;
    case ObservationKind::kBelief:
      encoder_.EncodeSad(state_, player, &greedy_record_, /*with_greedy=*/false, out);
      break;
    case ObservationKind::kSad:
      encoder_.EncodeSad(state_, player, &greedy_record_, /*with_greedy=*/true, out);
      break;
  }
  ToPlayerView(player, out);
}

void HanabiEnv::WriteAllObservations(absl::Span<float> out) const {
  if (options_.observation == ObservationKind::kCanonical) {
    Environment::WriteAllObservations(out);
    return;
  }
  encoder_.EncodeSadAll(state_, &greedy_record_, options_.observation == ObservationKind::kSad,
                        out);
  if (!permuted_) return;
  const int size = ObservationSize();
  for (int p = 0; p < game_->num_players(); ++p) ToPlayerView(p, out.subspan(p * size, size));
}

void HanabiEnv::WriteAuxTargets(int player, absl::Span<float> out) const {
  encoder_.EncodeCardStatus(state_, player, out);
}

}  // namespace hanabi
