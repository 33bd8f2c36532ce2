#include "play/play_game.h"

#include <algorithm>
#include <fstream>
#include <sstream>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"
#include "common/model/evaluation.h"
#include "common/model/game_group.h"
#include "common/model/torch_error.h"
#include "common/wire/run_config.h"
#include "google/protobuf/text_format.h"
#include "nlohmann/json.hpp"

namespace hanabi::play {
namespace {

using Json = nlohmann::ordered_json;

// evaluate's game 0 for `seed`, without a cut-off (the paper's evaluation protocol), dealt.
absl::StatusOr<std::unique_ptr<HanabiEnv>> DealtEnvironment(const hanabi_sad::GameConfig& game,
                                                            uint32_t seed) {
  if (game.kind() != hanabi_sad::GameConfig::HANABI) {
    return absl::InvalidArgumentError(
        absl::StrCat("play plays Hanabi; this agent's game is ", GameIdentity(game)));
  }
  ASSIGN_OR_RETURN(std::unique_ptr<Environment> env,
                   EvaluationEnvironment(game, seed, /*max_steps=*/0));
  env->Reset();
  return std::unique_ptr<HanabiEnv>(static_cast<HanabiEnv*>(env.release()));
}

// "card 2", "cards 1 and 4", "cards 1, 3 and 5" for the slots set in `slots`.
std::string SlotsText(uint8_t slots) {
  std::vector<int> numbers;
  for (int s = 0; s < 8; ++s) {
    if ((slots >> s) & 1) numbers.push_back(s + 1);
  }
  if (numbers.empty()) return "no card";  // an illegal hint, named in its refusal
  if (numbers.size() == 1) return absl::StrCat("card ", numbers[0]);
  const int last = numbers.back();
  numbers.pop_back();
  return absl::StrCat("cards ", absl::StrJoin(numbers, ", "), " and ", last);
}

// What a hint says: "red", "3s".
std::string HintValue(const Move& move) {
  return move.type == MoveType::kRevealColor ? ColorName(move.color)
                                             : absl::StrCat(move.rank + 1, "s");
}

}  // namespace

std::string ColorName(int color) {
  static constexpr const char* kNames[] = {"red", "yellow", "green", "white", "blue"};
  return color >= 0 && color < 5 ? kNames[color] : std::string(1, ColorChar(color));
}

std::string CardText(const Game& game, int card) {
  return std::string{ColorChar(game.CardColor(card)), RankChar(game.CardRank(card))};
}

std::string MadeMoveText(const State& after, const MoveRecord& record,
                         const std::vector<std::string>& names) {
  const Game& game = after.game();
  const std::string& who = names[record.player];
  const Move& move = record.move;
  const std::string card =
      record.color >= 0 ? CardText(game, game.CardIndex(record.color, record.rank)) : "";
  const std::string clue = record.information_token ? ", and a clue comes back" : "";
  switch (move.type) {
    case MoveType::kPlay:
      return absl::StrCat(who, " played ", card, " (card ", move.card_index + 1,
                          "): ", record.scored ? "it scores" : "it does not fit, a life is lost",
                          clue);
    case MoveType::kDiscard:
      return absl::StrCat(who, " discarded ", card, " (card ", move.card_index + 1, ")", clue);
    case MoveType::kRevealColor:
    case MoveType::kRevealRank: {
      const int target = (record.player + move.target_offset) % game.num_players();
      const bool one = (record.reveal_bitmask & (record.reveal_bitmask - 1)) == 0;
      return absl::StrCat(who, " told ", names[target], ": ", SlotsText(record.reveal_bitmask),
                          one ? " is " : " are ",
                          move.type == MoveType::kRevealColor
                              ? ColorName(move.color)
                              : absl::StrCat(move.rank + 1, one ? "" : "s"));
    }
  }
  return who;
}

std::string MoveIntentText(const State& state, int uid, const std::vector<std::string>& names) {
  const Game& game = state.game();
  const Move& move = game.GetMove(uid);
  switch (move.type) {
    case MoveType::kPlay:
      return absl::StrCat("Play card ", move.card_index + 1);
    case MoveType::kDiscard:
      return absl::StrCat("Discard card ", move.card_index + 1);
    case MoveType::kRevealColor:
    case MoveType::kRevealRank: {
      const int target = (state.CurrentPlayer() + move.target_offset) % game.num_players();
      return absl::StrCat("Tell ", names[target], ": ", HintValue(move), " (",
                          SlotsText(state.RecordFor(uid).reveal_bitmask), ")");
    }
  }
  return game.MoveString(uid);
}

std::string PlayRecord::ToJson() const {
  google::protobuf::TextFormat::Printer printer;
  printer.SetSingleLineMode(true);
  std::string game_text;
  printer.PrintToString(game, &game_text);
  Json json = {{"seed", seed},         {"score", score},           {"moves", moves},
               {"finished", finished}, {"human_seat", human_seat}, {"names", names},
               {"agent", agent},       {"game", game_text}};
  if (!game_id.empty()) json["game_id"] = game_id;
  return json.dump();
}

absl::StatusOr<PlayRecord> PlayRecord::FromJson(const std::string& text) {
  const Json json = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!json.is_object()) return absl::InvalidArgumentError("a game record is one JSON object");
  PlayRecord record;
  try {
    record.seed = json.at("seed").get<uint32_t>();
    record.moves = json.at("moves").get<std::vector<int>>();
    record.score = json.value("score", 0);
    record.finished = json.value("finished", false);
    record.human_seat = json.value("human_seat", 0);
    record.names = json.value("names", std::vector<std::string>{});
    record.agent = json.value("agent", std::string());
    record.game_id = json.value("game_id", std::string());
    const std::string game_text = json.at("game").get<std::string>();
    if (!google::protobuf::TextFormat::ParseFromString(game_text, &record.game)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "the game record's \"game\" is not a GameConfig in text format: ", game_text));
    }
  } catch (const Json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        "a game record needs \"seed\" (a number), \"moves\" (move ids) and \"game\" (text): ",
        e.what()));
  }
  return record;
}

absl::StatusOr<PlayRecord> PlayRecord::Read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  return FromJson(text.str());
}

absl::StatusOr<ReplayOutcome> Replay(const PlayRecord& record) {
  ASSIGN_OR_RETURN(std::unique_ptr<HanabiEnv> env, DealtEnvironment(record.game, record.seed));
  for (size_t i = 0; i < record.moves.size(); ++i) {
    if (absl::Status s = env->Step(record.moves[i], record.moves[i]); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("move ", i, " of the record (", record.moves[i], "): ", s.message()));
    }
  }
  if (record.finished && env->Score() != record.score) {
    return absl::FailedPreconditionError(
        absl::StrCat("the record says score ", record.score, "; its moves reach ", env->Score()));
  }
  ReplayOutcome outcome;
  outcome.score = env->Score();
  for (int c = 0; c < env->game().num_colors(); ++c) outcome.fireworks += env->state().Firework(c);
  return outcome;
}

absl::Status PlayGameOptions::Validate() const {
  if (game.kind() != hanabi_sad::GameConfig::HANABI) {
    return absl::InvalidArgumentError(
        absl::StrCat("play plays Hanabi; this agent's game is ", GameIdentity(game)));
  }
  if (!agent) return absl::InvalidArgumentError("play needs an agent");
  if (human_seat < 0 || human_seat >= game.players()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the person's seat must be 0 to ", game.players() - 1, ", not ", human_seat));
  }
  if (human_name.empty()) return absl::InvalidArgumentError("the person's name is empty");
  ASSIGN_OR_RETURN(GameShape shape, ShapeOf(game));
  const R2d2Options& net = agent->options();
  if (net.observation_size != shape.observation_size || net.num_actions != shape.num_actions) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the agent takes ", net.observation_size, " observation values and ", net.num_actions,
        " actions; its game has ", shape.observation_size, " and ", shape.num_actions));
  }
  return absl::OkStatus();
}

PlayGame::PlayGame(PlayGameOptions options, std::unique_ptr<HanabiEnv> env)
    : options_(std::move(options)), env_(std::move(env)) {
  const int players = env_->NumPlayers();
  for (int p = 0; p < players; ++p) {
    names_.push_back(p == options_.human_seat ? options_.human_name : absl::StrCat("Agent ", p));
  }
  hidden_.resize(players);
  q_.resize(players);
  for (int p = 0; p < players; ++p) {
    if (p != options_.human_seat) hidden_[p] = options_.agent->InitialHidden(1);
  }
  episode_ = std::make_unique<EpisodeRecorder>(env_.get());
  episode_->Begin();
}

absl::StatusOr<std::unique_ptr<PlayGame>> PlayGame::Create(PlayGameOptions options) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(std::unique_ptr<HanabiEnv> env, DealtEnvironment(options.game, options.seed));
  std::unique_ptr<PlayGame> game(new PlayGame(std::move(options), std::move(env)));
  RETURN_IF_ERROR(game->Start());
  RETURN_IF_ERROR(game->AgentsMove());
  return game;
}

absl::StatusOr<std::unique_ptr<PlayGame>> PlayGame::Resume(PlayGameOptions options,
                                                           const PlayRecord& record) {
  if (!SameGame(options.game, record.game)) {
    return absl::FailedPreconditionError(
        absl::StrCat("the game in progress is of another game: ", GameIdentity(record.game),
                     "; the agent plays ", GameIdentity(options.game)));
  }
  options.seed = record.seed;
  options.human_seat = record.human_seat;
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(std::unique_ptr<HanabiEnv> env, DealtEnvironment(options.game, options.seed));
  std::unique_ptr<PlayGame> game(new PlayGame(std::move(options), std::move(env)));
  RETURN_IF_ERROR(game->Start());
  for (size_t i = 0; i < record.moves.size(); ++i) {
    const int uid = record.moves[i];
    if (game->finished()) {
      return absl::InvalidArgumentError(
          absl::StrCat("the record goes on after the game ended, at move ", i));
    }
    if (game->your_turn()) {
      if (absl::Status s = game->CheckHumanMove(uid); !s.ok()) {
        return absl::InvalidArgumentError(
            absl::StrCat("move ", i, " of the record: ", s.message()));
      }
      RETURN_IF_ERROR(game->Make(uid, {}));
      continue;
    }
    std::vector<WeighedMove> top = game->TopMoves(game->env_->CurrentPlayer(), 3);
    if (top.front().uid != uid) {
      return absl::FailedPreconditionError(
          absl::StrCat("the agent now plays ", game->env_->game().MoveString(top.front().uid),
                       " where move ", i, " of the record is ", game->env_->game().MoveString(uid),
                       ": the record was played with other weights"));
    }
    RETURN_IF_ERROR(game->Make(uid, std::move(top)));
  }
  RETURN_IF_ERROR(game->AgentsMove());
  return game;
}

absl::Status PlayGame::Start() {
  // A game hanab.live has no variant for (fewer than 3 colours, other tokens) is played and
  // saved without its hanab.live form.
  exports_hanab_live_ = HanabLiveVariantFor(env_->game()).ok();
  if (exports_hanab_live_) RETURN_IF_ERROR(hanab_live_.Begin(*env_));
  return Observe();
}

absl::Status PlayGame::Observe() {
  if (env_->Terminal()) return absl::OkStatus();
  const int players = env_->NumPlayers();
  std::vector<float> obs(env_->ObservationSize());
  std::vector<float> legal(env_->NumActions());
  torch::NoGradGuard no_grad;
  const torch::Device device = options_.agent->parameters().front().device();
  try {
    for (int p = 0; p < players; ++p) {
      if (p == options_.human_seat) continue;
      env_->WriteObservation(p, absl::MakeSpan(obs));
      env_->WriteLegalMask(p, absl::MakeSpan(legal));
      const torch::Tensor o =
          torch::from_blob(obs.data(), {1, 1, static_cast<int64_t>(obs.size())}).to(device);
      const torch::Tensor m =
          torch::from_blob(legal.data(), {1, 1, static_cast<int64_t>(legal.size())}).to(device);
      R2d2Output out = options_.agent->Forward(o, hidden_[p], m, Pass::kActing);
      hidden_[p] = out.hidden;
      const torch::Tensor q = out.q.reshape({-1}).to(torch::kCPU).contiguous();
      q_[p].assign(q.data_ptr<float>(), q.data_ptr<float>() + q.numel());
    }
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("the agent's network: ", TorchErrorMessage(e)));
  }
  return absl::OkStatus();
}

std::vector<WeighedMove> PlayGame::TopMoves(int seat, int count) const {
  const uint64_t legal = env_->LegalActions(seat);
  std::vector<WeighedMove> moves;
  for (int uid = 0; uid < env_->NoOpAction(); ++uid) {
    if ((legal >> uid) & 1) {
      moves.push_back({uid, q_[seat][uid], MoveIntentText(env_->state(), uid, names_)});
    }
  }
  // Best first; on ties the lower id first, as GreedyLegalAction picks.
  std::stable_sort(moves.begin(), moves.end(),
                   [](const WeighedMove& a, const WeighedMove& b) { return a.q > b.q; });
  if (static_cast<int>(moves.size()) > count) moves.resize(count);
  return moves;
}

absl::Status PlayGame::AgentsMove() {
  while (!env_->Terminal() && env_->CurrentPlayer() != options_.human_seat) {
    const int seat = env_->CurrentPlayer();
    std::vector<WeighedMove> top = TopMoves(seat, 3);
    const int uid = GreedyLegalAction(q_[seat], env_->LegalActions(seat));
    if (top.empty() || top.front().uid != uid) {
      return absl::InternalError("the agent's best move is not its greedy move");
    }
    RETURN_IF_ERROR(Make(uid, std::move(top)));
  }
  return absl::OkStatus();
}

absl::Status PlayGame::Make(int uid, std::vector<WeighedMove> considered) {
  const int player = env_->CurrentPlayer();
  const int turn = env_->StepCount();
  if (exports_hanab_live_) RETURN_IF_ERROR(hanab_live_.RecordMove(*env_, uid));
  episode_->RecordStep(uid, uid);
  RETURN_IF_ERROR(env_->Step(uid, uid));
  episode_->RecordReward(env_->Reward());
  moves_.push_back({turn, player, uid,
                    MadeMoveText(env_->state(), env_->state().LastMove(), names_),
                    std::move(considered)});
  uids_.push_back(uid);
  return Observe();
}

absl::Status PlayGame::CheckHumanMove(int uid) const {
  if (env_->Terminal()) return absl::InvalidArgumentError("the game is over: deal a new one");
  if (!your_turn()) {
    return absl::InvalidArgumentError(
        absl::StrCat("it is ", names_[env_->CurrentPlayer()], "'s turn, not yours"));
  }
  if (uid < 0 || uid >= env_->NoOpAction()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "move ", uid, " is no move of this game (moves are 0 to ", env_->NoOpAction() - 1, ")"));
  }
  if (((env_->LegalActions(options_.human_seat) >> uid) & 1) == 0) {
    const State& state = env_->state();
    const Move& move = env_->game().GetMove(uid);
    std::string why = "it is not legal now";
    if (move.type == MoveType::kDiscard &&
        state.InformationTokens() == env_->game().max_information_tokens()) {
      why = "all clue tokens are in hand, so nothing may be discarded";
    } else if (move.type == MoveType::kRevealColor || move.type == MoveType::kRevealRank) {
      why = state.InformationTokens() == 0 ? "no clue token is left"
                                           : "a hint must point at one card or more";
    } else if (move.card_index >= state.HandCount(options_.human_seat)) {
      why = "your hand has fewer cards";
    }
    return absl::InvalidArgumentError(
        absl::StrCat(MoveIntentText(state, uid, names_), " is not allowed: ", why));
  }
  return absl::OkStatus();
}

absl::Status PlayGame::HumanMove(int uid) {
  RETURN_IF_ERROR(CheckHumanMove(uid));
  RETURN_IF_ERROR(Make(uid, {}));
  return AgentsMove();
}

std::string PlayGame::EndText() const {
  const State& state = env_->state();
  switch (state.Status()) {
    case EndStatus::kNotFinished:
      return "";
    case EndStatus::kOutOfLifeTokens:
      return "the last life was lost: the game scores 0";
    case EndStatus::kOutOfCards:
      return absl::StrCat("the deck ran out and everyone had a last turn: score ", state.Score());
    case EndStatus::kCompletedFireworks:
      return absl::StrCat("every firework is complete: a perfect ", state.Score());
  }
  return "";
}

std::vector<WeighedMove> PlayGame::LegalMoves() const {
  std::vector<WeighedMove> moves;
  if (!your_turn()) return moves;
  const uint64_t legal = env_->LegalActions(options_.human_seat);
  for (int uid = 0; uid < env_->NoOpAction(); ++uid) {
    if ((legal >> uid) & 1) moves.push_back({uid, 0, MoveIntentText(env_->state(), uid, names_)});
  }
  return moves;
}

PlayRecord PlayGame::Record() const {
  PlayRecord record;
  record.game = options_.game;
  record.seed = options_.seed;
  record.human_seat = options_.human_seat;
  record.names = names_;
  record.moves = uids_;
  record.score = env_->Score();
  record.finished = env_->Terminal();
  record.agent = options_.agent_name;
  return record;
}

absl::StatusOr<std::string> PlayGame::HanabLiveJson() const {
  if (!exports_hanab_live_) {
    return HanabLiveVariantFor(env_->game()).status();
  }
  return hanab_live_.Finish(*env_, names_, absl::StrCat(options_.seed));
}

hanabi_sad::Episode PlayGame::Episode() const {
  // Copy the recorder's state: Finish clears it, and the game may go on being shown.
  EpisodeRecorder copy = *episode_;
  return copy.Finish("play", options_.seed, /*initial_priority=*/0, env_->Score(),
                     /*epsilon=*/0, /*weights_version=*/0);
}

}  // namespace hanabi::play
