#include "common/wire/run_config.h"

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "common/base/status_macros.h"
#include "common/hanabi/hanabi_env.h"
#include "common/hanabi/lever_game.h"
#include "common/hanabi/matrix_game.h"
#include "common/wire/model_limits.h"
#include "google/protobuf/io/tokenizer.h"
#include "google/protobuf/text_format.h"

namespace hanabi {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using hanabi_sad::GameConfig;
using hanabi_sad::RunConfig;

// Collects the parser's first error with its position.
class ErrorCollector : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, int column, const std::string& message) override {
    if (error_.empty())
      error_ = absl::StrCat("line ", line + 1, ", column ", column + 1, ": ", message);
  }
  const std::string& error() const { return error_; }

 private:
  std::string error_;
};

absl::Status SetScalar(Message* message, const FieldDescriptor* field, const std::string& value,
                       const std::string& path) {
  const auto* reflection = message->GetReflection();
  auto bad = [&](absl::string_view expected) {
    return absl::InvalidArgumentError(
        absl::StrCat("config field '", path, "': '", value, "' is not ", expected));
  };
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32: {
      int32_t v;
      if (!absl::SimpleAtoi(value, &v)) return bad("an integer");
      reflection->SetInt32(message, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_INT64: {
      int64_t v;
      if (!absl::SimpleAtoi(value, &v)) return bad("an integer");
      reflection->SetInt64(message, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_UINT32: {
      uint32_t v;
      if (!absl::SimpleAtoi(value, &v)) return bad("a non-negative integer");
      reflection->SetUInt32(message, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_UINT64: {
      uint64_t v;
      if (!absl::SimpleAtoi(value, &v)) return bad("a non-negative integer");
      reflection->SetUInt64(message, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_DOUBLE: {
      double v;
      if (!absl::SimpleAtod(value, &v)) return bad("a number");
      reflection->SetDouble(message, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_FLOAT: {
      float v;
      if (!absl::SimpleAtof(value, &v)) return bad("a number");
      reflection->SetFloat(message, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_BOOL: {
      bool v;
      if (!absl::SimpleAtob(value, &v)) return bad("true or false");
      reflection->SetBool(message, field, v);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_STRING:
      reflection->SetString(message, field, value);
      return absl::OkStatus();
    case FieldDescriptor::CPPTYPE_ENUM: {
      const auto* enum_value = field->enum_type()->FindValueByName(value);
      if (enum_value == nullptr) {
        std::string names;
        for (int i = 0; i < field->enum_type()->value_count(); ++i) {
          absl::StrAppend(&names, i ? ", " : "", field->enum_type()->value(i)->name());
        }
        return bad(absl::StrCat("one of ", names));
      }
      reflection->SetEnum(message, field, enum_value);
      return absl::OkStatus();
    }
    case FieldDescriptor::CPPTYPE_MESSAGE:
      break;
  }
  return absl::InvalidArgumentError(absl::StrCat("config field '", path, "' is a message"));
}

absl::Status FieldError(absl::string_view field, absl::string_view problem) {
  return absl::InvalidArgumentError(absl::StrCat("config field '", field, "' ", problem));
}

absl::StatusOr<GameParameters> HanabiParameters(const GameConfig& game) {
  // The preset alone first, so an unknown name is not confused with a bad player count.
  auto params = GameParameters::FromPreset(game.preset(), kMinPlayers);
  if (!params.ok()) return FieldError("game.preset", params.status().message());
  params->players = game.players();
  if (game.has_colors()) params->colors = game.colors();
  if (game.has_ranks()) params->ranks = game.ranks();
  if (game.has_hand_size()) params->hand_size = game.hand_size();
  if (game.has_max_information_tokens()) {
    params->max_information_tokens = game.max_information_tokens();
  }
  if (game.has_max_life_tokens()) params->max_life_tokens = game.max_life_tokens();
  params->random_start_player = game.random_start_player();
  if (auto s = params->Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("config section 'game': ", s.message()));
  }
  return params;
}

}  // namespace

absl::StatusOr<RunConfig> ParseRunConfig(const std::string& text, const std::string& source) {
  RunConfig config;
  google::protobuf::TextFormat::Parser parser;
  ErrorCollector errors;
  parser.RecordErrorsTo(&errors);
  if (!parser.ParseFromString(text, &config)) {
    return absl::InvalidArgumentError(absl::StrCat(source, ": ", errors.error()));
  }
  return config;
}

absl::StatusOr<RunConfig> LoadRunConfig(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read config file ", path));
  std::stringstream text;
  text << in.rdbuf();
  return ParseRunConfig(text.str(), absl::StrCat("config file ", path));
}

absl::Status ApplyOverride(const std::string& assignment, RunConfig* config) {
  const size_t eq = assignment.find('=');
  if (eq == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("config override '", assignment, "' is not of the form field=value"));
  }
  const std::string path = assignment.substr(0, eq);
  const std::string value = assignment.substr(eq + 1);
  Message* message = config;
  const std::vector<std::string> parts = absl::StrSplit(path, '.');
  for (size_t i = 0; i < parts.size(); ++i) {
    const FieldDescriptor* field = message->GetDescriptor()->FindFieldByName(parts[i]);
    if (field == nullptr || field->is_repeated()) {
      return absl::InvalidArgumentError(absl::StrCat("config override: no field '", path, "'"));
    }
    if (i + 1 < parts.size()) {
      if (field->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) {
        return absl::InvalidArgumentError(absl::StrCat("config override: no field '", path, "'"));
      }
      message = message->GetReflection()->MutableMessage(message, field);
      continue;
    }
    return SetScalar(message, field, value, path);
  }
  return absl::InvalidArgumentError(absl::StrCat("config override: no field '", path, "'"));
}

namespace {

absl::Status ValidateActorConfig(const hanabi_sad::ActorConfig& actor) {
  // The upper bounds here and below are far beyond any run's and keep what follows from them
  // (threads, buffers, float conversions in LibTorch) possible; every accepted value runs
  // (run_config_test's ExtremeValuesAreRefusedByNameOrRun, trainer_test's).
  if (actor.threads() < 0 || actor.threads() > 1024) {
    return FieldError("actor.threads", "must be in [0, 1024] (0: one per core)");
  }
  if (actor.games_per_thread() < 1 || actor.games_per_thread() > 100000) {
    return FieldError("actor.games_per_thread", "must be in [1, 100000]");
  }
  if (actor.device() != "cpu" && actor.device().rfind("cuda", 0) != 0) {
    return FieldError("actor.device", "must be cpu, cuda or cuda:N");
  }
  if (!(actor.base_epsilon() >= 0 && actor.base_epsilon() <= 1)) {
    return FieldError("actor.base_epsilon", "must be in [0, 1]");
  }
  if (!(actor.epsilon_alpha() >= 0 && actor.epsilon_alpha() <= 1000)) {
    return FieldError("actor.epsilon_alpha", "must be in [0, 1000]");
  }
  if (actor.epsilon_anneal_updates() < 0) {
    return FieldError("actor.epsilon_anneal_updates", "must be >= 0");
  }
  if (actor.send_queue_episodes() < 1 || actor.send_queue_episodes() > (1 << 20)) {
    return FieldError("actor.send_queue_episodes", "must be in [1, 2^20]");
  }
  if (!(actor.weights_poll_s() >= 0.001)) {
    return FieldError("actor.weights_poll_s", "must be at least 0.001 (1 ms)");
  }
  if (actor.log_interval_s() < 1) return FieldError("actor.log_interval_s", "must be >= 1");
  if (actor.num_actors() < 1 || actor.num_actors() > 100000) {
    return FieldError("actor.num_actors", "must be in [1, 100000]");
  }
  if (!(actor.lease_s() >= 1 && actor.lease_s() <= 86400)) {
    return FieldError("actor.lease_s", "must be in [1, 86400] seconds");
  }
  // Leases renew on their own schedule (every lease_s / 4), but the learner's status knows an
  // actor by its weights requests: one that polls less often than its lease lasts would hold
  // a slot while the status shows it gone.
  if (!(actor.weights_poll_s() < actor.lease_s())) {
    return FieldError("actor.weights_poll_s",
                      absl::StrCat("must be less than actor.lease_s (", actor.lease_s(),
                                   " s): an actor polling weights less often than its lease "
                                   "lasts looks gone to the learner while it holds its slot"));
  }
  if (!WeightsEncodingOf(actor.weights_encoding()).ok()) {
    return FieldError(
        "actor.weights_encoding",
        absl::StrCat("'", actor.weights_encoding(), "' is none of float32, bfloat16 and float16"));
  }
  return absl::OkStatus();
}

absl::Status ValidateGameConfig(const GameConfig& game) {
  if (game.kind() == GameConfig::KIND_UNSPECIFIED) return FieldError("game.kind", "must be set");
  if (game.max_episode_length() < 1 || game.max_episode_length() > 1000) {
    return FieldError("game.max_episode_length", "must be in [1, 1000]");
  }
  if (game.kind() == GameConfig::MATRIX && game.players() != 2) {
    return FieldError("game.players", "must be 2 for the matrix game");
  }
  if (game.kind() == GameConfig::LEVER) {
    if (game.players() != 2) return FieldError("game.players", "must be 2 for the lever game");
    if (game.observation() == GameConfig::SAD) {
      return FieldError("game.observation",
                        "must not be SAD for the lever game: its players pick at once, so none "
                        "sees another's greedy action (use BELIEF)");
    }
  }
  if (game.shuffle_color() && game.kind() == GameConfig::MATRIX) {
    return FieldError("game.shuffle_color",
                      "the matrix game has no symmetry to shuffle (Hanabi's colours, the lever "
                      "game's levers)");
  }
  if (game.kind() == GameConfig::HANABI) {
    if (game.observation() == GameConfig::OBSERVATION_UNSPECIFIED) {
      return FieldError("game.observation", "must be set");
    }
    if (auto params = HanabiParameters(game); !params.ok()) return params.status();
  }
  return absl::OkStatus();
}

absl::Status ValidateReplayConfig(const hanabi_sad::ReplayConfig& replay) {
  // The sum tree indexes slots with int; 2^26 episodes is far beyond any machine's memory.
  if (replay.capacity() < 1 || replay.capacity() > (int64_t{1} << 26)) {
    return FieldError("replay.capacity", "must be in [1, 2^26]");
  }
  if (!(replay.alpha() >= 0 && replay.alpha() <= 1)) {
    return FieldError("replay.alpha", "must be in [0, 1]");
  }
  if (!(replay.beta() >= 0 && replay.beta() <= 1)) {
    return FieldError("replay.beta", "must be in [0, 1]");
  }
  if (replay.min_size_to_sample() < 1 || replay.min_size_to_sample() > replay.capacity()) {
    return FieldError("replay.min_size_to_sample", "must be in [1, replay.capacity]");
  }
  if (!(replay.samples_per_insert() >= 0 && replay.samples_per_insert() <= 1e6)) {
    return FieldError("replay.samples_per_insert", "must be in [0, 1e6] (0: no rate limiter)");
  }
  if (!(replay.samples_per_insert_tolerance() >= 0 &&
        replay.samples_per_insert_tolerance() <= 1e15)) {
    return FieldError("replay.samples_per_insert_tolerance", "must be in [0, 1e15]");
  }
  if (replay.checkpoint_interval_s() < 1) {
    return FieldError("replay.checkpoint_interval_s", "must be at least 1");
  }
  if (replay.stats_log_interval_s() < 1) {
    return FieldError("replay.stats_log_interval_s", "must be at least 1");
  }
  if (replay.max_message_bytes() < (1 << 20)) {
    return FieldError("replay.max_message_bytes", "must be at least 1 MiB");
  }
  if (replay.listen_address().empty()) return FieldError("replay.listen_address", "must be set");
  if (replay.wal_sync_interval_ms() < -1) {
    return FieldError("replay.wal_sync_interval_ms", "must be >= -1 (-1: no write-ahead log)");
  }
  if (replay.max_sample_batch() < 1 || replay.max_sample_batch() > (1 << 16)) {
    return FieldError("replay.max_sample_batch", "must be in [1, 65536]");
  }
  if (replay.max_insert_streams() < 0) {
    return FieldError("replay.max_insert_streams",
                      "must be >= 0 (0: sized by the server's open-file limit)");
  }
  if (replay.max_insert_streams_per_connection() < 1) {
    return FieldError("replay.max_insert_streams_per_connection", "must be at least 1");
  }
  if (replay.insert_stream_idle_s() < 1) {
    return FieldError("replay.insert_stream_idle_s", "must be at least 1");
  }
  // A segment holds at least one record of the largest size (64 MiB).
  if (replay.log_segment_bytes() < (int64_t{1} << 20)) {
    return FieldError("replay.log_segment_bytes", "must be at least 1 MiB");
  }
  if (replay.max_sample_streams() < 1) {
    return FieldError("replay.max_sample_streams", "must be at least 1");
  }
  if (replay.max_bytes() < 0) return FieldError("replay.max_bytes", "must be >= 0 (0: no bound)");

  return absl::OkStatus();
}

// The method set, and fit for the game: the SAD methods need the greedy-action input, VDN must
// not have it, and the small games have neither cards nor greedy actions to see.
absl::Status ValidateMethod(const GameConfig& game, const hanabi_sad::LearnerConfig& learner) {
  if (learner.method() == hanabi_sad::LearnerConfig::METHOD_UNSPECIFIED) {
    return FieldError("learner.method", "must be set");
  }
  if (game.kind() == GameConfig::HANABI) {
    // IQL takes either: with SAD it is independent learners with the greedy-action input (the
    // reference's IQL + SAD); VDN with the greedy-action input is the SAD method.
    const auto method = learner.method();
    const bool sad_observation = game.observation() == GameConfig::SAD;
    if ((method == hanabi_sad::LearnerConfig::SAD ||
         method == hanabi_sad::LearnerConfig::SAD_AUX) &&
        !sad_observation) {
      return FieldError("game.observation",
                        "must be SAD for the SAD methods (they need the greedy-action input)");
    }
    if (method == hanabi_sad::LearnerConfig::VDN && sad_observation) {
      return FieldError("game.observation",
                        "must not be SAD for VDN (use BELIEF or CANONICAL; VDN with the "
                        "greedy-action input is the method SAD)");
    }
  }
  if (game.kind() == GameConfig::LEVER &&
      (learner.method() == hanabi_sad::LearnerConfig::SAD ||
       learner.method() == hanabi_sad::LearnerConfig::SAD_AUX)) {
    return FieldError("learner.method",
                      "must be IQL or VDN for the lever game (it has no greedy-action input)");
  }
  if (learner.method() == hanabi_sad::LearnerConfig::SAD_AUX && game.kind() != GameConfig::HANABI) {
    return FieldError("learner.method",
                      "SAD_AUX needs a Hanabi game (the matrix and lever games have no cards)");
  }
  return absl::OkStatus();
}

// The learner's batches against what the replay serves and its rate limiter allows.
absl::Status ValidateSampling(const hanabi_sad::LearnerConfig& learner,
                              const hanabi_sad::ReplayConfig& replay) {
  if (learner.batch_size() < 1) return FieldError("learner.batch_size", "must be at least 1");
  if (learner.batch_size() > replay.capacity()) {
    return FieldError("learner.batch_size", "must not exceed replay.capacity");
  }
  if (learner.batch_size() > replay.max_sample_batch()) {
    return FieldError("learner.batch_size", "must not exceed replay.max_sample_batch");
  }
  if (replay.samples_per_insert() > 0 && !(replay.samples_per_insert_tolerance() >=
                                           learner.batch_size() + replay.samples_per_insert())) {
    return FieldError("replay.samples_per_insert_tolerance",
                      absl::StrCat("must be at least learner.batch_size + samples_per_insert (",
                                   learner.batch_size() + replay.samples_per_insert(),
                                   "), or a batch and the next insert could wait for each other"));
  }
  return absl::OkStatus();
}

absl::Status ValidateLearnerConfig(const hanabi_sad::LearnerConfig& learner) {
  if (learner.td_loss() == hanabi_sad::LearnerConfig::TD_LOSS_UNSPECIFIED) {
    return FieldError("learner.td_loss", "must be set (HUBER or SQUARED)");
  }
  if (learner.optimizer() == hanabi_sad::LearnerConfig::OPTIMIZER_UNSPECIFIED) {
    return FieldError("learner.optimizer", "must be set (ADAM or SGD)");
  }
  // LibTorch computes in float: a learning rate of 1e38 overflows it inside Adam's step (an
  // exception, once a service's end). 1000 is far beyond any that trains.
  if (!(learner.learning_rate() > 0 && learner.learning_rate() <= 1000)) {
    return FieldError("learner.learning_rate", "must be in (0, 1000]");
  }
  // Below float's range it is 0 in LibTorch, and Adam divides a zero moment by it: NaN.
  if (!(learner.adam_eps() >= 1e-30 && learner.adam_eps() <= 1)) {
    return FieldError("learner.adam_eps", "must be in [1e-30, 1]");
  }
  if (!(learner.gamma() > 0 && learner.gamma() <= 1)) {
    return FieldError("learner.gamma", "must be in (0, 1]");
  }
  if (learner.n_step() < 1 || learner.n_step() > 1000) {
    return FieldError("learner.n_step", "must be in [1, 1000]");
  }
  if (learner.target_sync_interval() < 1) {
    return FieldError("learner.target_sync_interval", "must be at least 1");
  }
  if (!(learner.max_grad_norm() > 0 && learner.max_grad_norm() <= 1e30)) {
    return FieldError("learner.max_grad_norm", "must be in (0, 1e30] (1e30: no clipping)");
  }
  if (!(learner.aux_weight() >= 0 && learner.aux_weight() <= 1000)) {
    return FieldError("learner.aux_weight", "must be in [0, 1000]");
  }
  if (learner.device() != "cpu" && learner.device().rfind("cuda", 0) != 0) {
    return FieldError("learner.device", "must be cpu, cuda or cuda:N");
  }
  if (learner.unpacking() != "auto" && learner.unpacking() != "ahead" &&
      learner.unpacking() != "in_step") {
    return FieldError("learner.unpacking", absl::StrCat("'", learner.unpacking(),
                                                        "' is none of auto, ahead and in_step"));
  }
  if (learner.publish_interval() < 1) {
    return FieldError("learner.publish_interval", "must be at least 1");
  }
  if (learner.log_interval_s() < 1) return FieldError("learner.log_interval_s", "must be >= 1");
  if (learner.checkpoint_interval_s() < 0) {
    return FieldError("learner.checkpoint_interval_s", "must be >= 0 (0: no time limit)");
  }
  if (learner.checkpoint_interval() < 1) {
    return FieldError("learner.checkpoint_interval", "must be at least 1");
  }
  if (learner.max_updates() < 0) return FieldError("learner.max_updates", "must be >= 0");
  if (learner.keep_checkpoints() < 1) {
    return FieldError("learner.keep_checkpoints", "must be at least 1");
  }
  if (learner.listen_address().empty()) return FieldError("learner.listen_address", "must be set");
  if (learner.eval_interval() < 0) return FieldError("learner.eval_interval", "must be >= 0");
  if (learner.eval_games() < 1 || learner.eval_games() > 1000000) {
    return FieldError("learner.eval_games", "must be in [1, 1000000]");
  }
  if (learner.eval_max_steps() < 0) {
    return FieldError("learner.eval_max_steps", "must be >= 0 (0: no step cap)");
  }
  if (learner.max_nonfinite_steps() < 1) {
    return FieldError("learner.max_nonfinite_steps", "must be at least 1");
  }
  if (learner.checkpoint_failure_timeout_s() < 0) {
    return FieldError("learner.checkpoint_failure_timeout_s", "must be >= 0 (0: never fatal)");
  }
  return absl::OkStatus();
}

absl::Status ValidateModelConfig(const hanabi_sad::ModelConfig& model, const GameConfig& game) {
  // Four times the paper's width, four times its depth: beyond, one network's Adam state alone
  // is gigabytes.
  if (model.hidden_size() < 1 || model.hidden_size() > 2048) {
    return FieldError("model.hidden_size", "must be in [1, 2048]");
  }
  if (model.lstm_layers() < 1 || model.lstm_layers() > 8) {
    return FieldError("model.lstm_layers", "must be in [1, 8]");
  }
  if (model.fc_layers() < 1 || model.fc_layers() > 2) {
    return FieldError("model.fc_layers", "must be 1 or 2");
  }
  if (model.tabular()) {
    ASSIGN_OR_RETURN(auto shape, ShapeOf(game));
    if (shape.observation_size > kMaxTabularObservation) {
      return FieldError("model.tabular",
                        absl::StrCat("needs observations of at most ", kMaxTabularObservation,
                                     " values; this game's have ", shape.observation_size));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateRunConfig(const RunConfig& config) {
  RETURN_IF_ERROR(ValidateGameConfig(config.game()));
  RETURN_IF_ERROR(ValidateReplayConfig(config.replay()));
  RETURN_IF_ERROR(ValidateMethod(config.game(), config.learner()));
  RETURN_IF_ERROR(ValidateSampling(config.learner(), config.replay()));
  RETURN_IF_ERROR(ValidateLearnerConfig(config.learner()));
  RETURN_IF_ERROR(ValidateModelConfig(config.model(), config.game()));
  return ValidateActorConfig(config.actor());
}

absl::StatusOr<RunConfig> ResolveRunConfig(const std::string& path,
                                           const std::vector<std::string>& overrides) {
  RunConfig config;
  if (!path.empty()) {
    ASSIGN_OR_RETURN(auto loaded, LoadRunConfig(path));
    config = std::move(loaded);
  }
  for (const std::string& o : overrides) {
    RETURN_IF_ERROR(ApplyOverride(o, &config));
  }
  RETURN_IF_ERROR(ValidateRunConfig(config));
  return config;
}

namespace {

absl::StatusOr<std::unique_ptr<Environment>> MakeEnvironment(const GameConfig& game, uint32_t seed,
                                                             int draws_after_deal,
                                                             bool shuffle_color) {
  if (game.kind() == GameConfig::MATRIX) {
    MatrixGameOptions options;
    options.seed = seed;
    options.greedy_action_input = game.observation() == GameConfig::SAD;
    return std::unique_ptr<Environment>(new MatrixGameEnv(options));
  }
  if (game.kind() == GameConfig::LEVER) {
    LeverGameOptions options;
    options.seed = seed;
    options.shuffle_levers = shuffle_color;
    return std::unique_ptr<Environment>(new LeverGameEnv(options));
  }
  ASSIGN_OR_RETURN(auto params, HanabiParameters(game));
  HanabiEnvOptions options;
  options.params = params;
  options.params.seed = seed;
  options.max_episode_length = game.max_episode_length();
  options.draws_after_deal = draws_after_deal;
  options.shuffle_color = shuffle_color;
  switch (game.observation()) {
    case GameConfig::CANONICAL:
      options.observation = ObservationKind::kCanonical;
      break;
    case GameConfig::BELIEF:
      options.observation = ObservationKind::kBelief;
      break;
    default:
      options.observation = ObservationKind::kSad;
      break;
  }
  ASSIGN_OR_RETURN(auto env, HanabiEnv::Create(options));
  return std::unique_ptr<Environment>(env.release());
}

}  // namespace

absl::StatusOr<std::unique_ptr<Environment>> CreateEnvironment(const GameConfig& game,
                                                               uint32_t seed,
                                                               int draws_after_deal) {
  return MakeEnvironment(game, seed, draws_after_deal, /*shuffle_color=*/false);
}

absl::StatusOr<std::unique_ptr<Environment>> CreateTrainingEnvironment(const GameConfig& game,
                                                                       uint32_t seed) {
  return MakeEnvironment(game, seed, 0, game.shuffle_color());
}

absl::StatusOr<GameShape> ShapeOf(const GameConfig& game) {
  ASSIGN_OR_RETURN(auto env, CreateEnvironment(game, 1));
  GameShape shape;
  shape.num_players = env->NumPlayers();
  shape.num_actions = env->NumActions();
  shape.observation_size = env->ObservationSize();
  shape.packed_words = env->PackedObservationWords();
  shape.aux_slots = env->AuxTargetSize() / 3;
  shape.max_score = env->MaxScore();
  shape.max_episode_length =
      game.kind() == GameConfig::HANABI ? game.max_episode_length() : env->MaxEpisodeLength();
  shape.seats_per_sequence = shape.num_players;
  return shape;
}

std::string GameIdentity(const GameConfig& game) {
  const char* observation = game.observation() == GameConfig::CANONICAL ? "canonical"
                            : game.observation() == GameConfig::BELIEF  ? "belief"
                                                                        : "sad";
  // CreateEnvironment: the lever game reads nothing of the config.
  if (game.kind() == GameConfig::LEVER) return "lever game";
  if (game.kind() == GameConfig::MATRIX) {
    // CreateEnvironment: the matrix game reads nothing but whether it has the greedy input.
    return absl::StrCat("matrix game, greedy-action input ",
                        game.observation() == GameConfig::SAD ? "yes" : "no");
  }
  auto params = HanabiParameters(game);
  if (!params.ok()) return absl::StrCat("invalid game: ", params.status().message());
  return absl::StrCat("hanabi players ", params->players, " colors ", params->colors, " ranks ",
                      params->ranks, " hand ", params->EffectiveHandSize(), " information tokens ",
                      params->max_information_tokens, " life tokens ", params->max_life_tokens,
                      " start player ", params->random_start_player ? "random" : "0",
                      ", observation ", observation, ", cut-off ", game.max_episode_length());
}

absl::StatusOr<hanabi_sad::DType> WeightsEncodingOf(const std::string& name) {
  if (name == "float32") return hanabi_sad::DTYPE_FLOAT32;
  if (name == "bfloat16") return hanabi_sad::DTYPE_BFLOAT16;
  if (name == "float16") return hanabi_sad::DTYPE_FLOAT16;
  return absl::InvalidArgumentError(
      absl::StrCat("weights encoding '", name, "' is none of float32, bfloat16 and float16"));
}

absl::StatusOr<GameShape> SequenceShapeOf(const RunConfig& config) {
  ASSIGN_OR_RETURN(auto shape, ShapeOf(config.game()));
  if (config.learner().method() == hanabi_sad::LearnerConfig::IQL) shape.seats_per_sequence = 1;
  return shape;
}

std::vector<std::string> ConfigOverridesFromArgs(int argc, char** argv) {
  std::vector<std::string> overrides;
  auto add = [&](absl::string_view value) {
    for (absl::string_view piece : absl::StrSplit(value, ',', absl::SkipEmpty())) {
      overrides.emplace_back(piece);
    }
  };
  for (int i = 1; i < argc; ++i) {
    const absl::string_view arg = argv[i];
    if (arg == "--") break;
    if (arg == "--set" || arg == "-set") {
      if (i + 1 < argc) add(argv[++i]);
    } else if (absl::StartsWith(arg, "--set=")) {
      add(arg.substr(6));
    } else if (absl::StartsWith(arg, "-set=")) {
      add(arg.substr(5));
    }
  }
  return overrides;
}

absl::Status CheckReplayAgreement(const RunConfig& learner, const RunConfig& replay) {
  const hanabi_sad::ReplayConfig& ours = learner.replay();
  const hanabi_sad::ReplayConfig& theirs = replay.replay();
  std::vector<std::string> differ;
  auto compare = [&](absl::string_view field, double a, double b) {
    if (a != b)
      differ.push_back(absl::StrCat("replay.", field, " ", b, " (this learner's: ", a, ")"));
  };
  compare("capacity", ours.capacity(), theirs.capacity());
  compare("min_size_to_sample", ours.min_size_to_sample(), theirs.min_size_to_sample());
  compare("samples_per_insert", ours.samples_per_insert(), theirs.samples_per_insert());
  compare("samples_per_insert_tolerance", ours.samples_per_insert_tolerance(),
          theirs.samples_per_insert_tolerance());
  if (theirs.samples_per_insert() > 0 &&
      learner.learner().batch_size() + theirs.samples_per_insert() >
          theirs.samples_per_insert_tolerance()) {
    differ.push_back(absl::StrCat("replay.samples_per_insert_tolerance ",
                                  theirs.samples_per_insert_tolerance(),
                                  " is below learner.batch_size + samples_per_insert (",
                                  learner.learner().batch_size() + theirs.samples_per_insert(),
                                  "): such a batch and the next insert would wait for each other"));
  }
  if (differ.empty()) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat("the replay server runs with ",
                                                    absl::StrJoin(differ, "; "),
                                                    "; start both with the same run config"));
}

}  // namespace hanabi
