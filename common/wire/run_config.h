// Reading, overriding and validating the run config (proto/run_config.proto) that every
// service accepts, and making the configured game's environment.
#ifndef HANABI_SAD_COMMON_WIRE_RUN_CONFIG_H_
#define HANABI_SAD_COMMON_WIRE_RUN_CONFIG_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/hanabi/environment.h"
#include "proto/run_config.pb.h"
#include "proto/tensor.pb.h"

namespace hanabi {

// Reads a text-format RunConfig. NOT_FOUND when the file cannot be read, INVALID_ARGUMENT
// with the line and column of a syntax error. The result is not yet validated.
absl::StatusOr<hanabi_sad::RunConfig> LoadRunConfig(const std::string& path);
// The same from the text itself; `source` names it in errors ("config file F").
absl::StatusOr<hanabi_sad::RunConfig> ParseRunConfig(const std::string& text,
                                                     const std::string& source);

// Sets one field from "path.to.field=value", e.g. "replay.capacity=65536" or
// "game.observation=BELIEF". INVALID_ARGUMENT naming the field for an unknown field, a
// message or repeated field, or a value that does not parse.
absl::Status ApplyOverride(const std::string& assignment, hanabi_sad::RunConfig* config);

// Checks every field the services rely on; the error names the first bad field.
absl::Status ValidateRunConfig(const hanabi_sad::RunConfig& config);

// Every --set value on a command line (`--set=V`, `--set V`, `-set=V`, `-set V`; none after
// "--"), in order, split at commas: absl keeps only the last of a repeated flag, and each --set
// is meant to add its overrides to the others'. What the mains pass to ResolveRunConfig.
std::vector<std::string> ConfigOverridesFromArgs(int argc, char** argv);

// --config FILE then each --set override, then validation: what each main does.
absl::StatusOr<hanabi_sad::RunConfig> ResolveRunConfig(const std::string& path,
                                                       const std::vector<std::string>& overrides);

// The shape of the configured game's episodes, as the replay server and learner check it.
struct GameShape {
  int num_players = 0;
  int num_actions = 0;       // with the no-op
  int observation_size = 0;  // floats per observation
  int packed_words = 0;      // uint64 words per packed observation
  int aux_slots = 0;         // own-hand slots with auxiliary targets; 0: none
  int max_episode_length = 0;
  int max_score = 0;
  // Seats each replay entry holds: num_players (whole episodes), or 1 for IQL, whose entries
  // are seat sequences as in the reference (see SequenceShapeOf).
  int seats_per_sequence = 0;
};

// The environment of the config's game. `seed` seeds its dealing stream; `draws_after_deal`
// as HanabiEnvOptions (the reference's evaluation deals: num_players). INVALID_ARGUMENT for
// game settings the engine rejects (naming the field).
// Plays in real colours whatever game.shuffle_color says: evaluation's environment.
absl::StatusOr<std::unique_ptr<Environment>> CreateEnvironment(const hanabi_sad::GameConfig& game,
                                                               uint32_t seed,
                                                               int draws_after_deal = 0);
// An actor's environment for training episodes: CreateEnvironment's, with game.shuffle_color's
// Other-Play permutations drawn at each reset.
absl::StatusOr<std::unique_ptr<Environment>> CreateTrainingEnvironment(
    const hanabi_sad::GameConfig& game, uint32_t seed);
absl::StatusOr<GameShape> ShapeOf(const hanabi_sad::GameConfig& game);
// What a game is, by meaning: for Hanabi the preset with every override applied (players,
// colours, ranks, hand size, tokens, start player), the observation and the training cut-off;
// for the matrix game whether it has SAD's greedy input; the lever game is one game. Not
// game.shuffle_color, which is how training sees a game, not which game it is. Configs that write
// the same game differently (a default spelled out, a preset's own value set again) have the same
// identity. One line of text, for messages and fingerprints; a game the engine rejects gets
// "invalid game: " and the reason, equal to no valid game's.
std::string GameIdentity(const hanabi_sad::GameConfig& game);
inline bool SameGame(const hanabi_sad::GameConfig& a, const hanabi_sad::GameConfig& b) {
  return GameIdentity(a) == GameIdentity(b);
}

// What a learner with config `learner` checks of the replay server it connects to, whose config
// is `replay` (beside the game, SameGame): the same capacity, warm-up and rate limiter
// (replay.capacity, min_size_to_sample, samples_per_insert, samples_per_insert_tolerance), and
// a tolerance the learner's batch fits (batch + samples_per_insert, or a batch and the next
// insert could each wait for the other). FAILED_PRECONDITION naming each differing field with
// both values.
absl::Status CheckReplayAgreement(const hanabi_sad::RunConfig& learner,
                                  const hanabi_sad::RunConfig& replay);

// The shape of the run's replay entries: the game's, with one seat per sequence for IQL.
absl::StatusOr<GameShape> SequenceShapeOf(const hanabi_sad::RunConfig& config);

// The wire dtype named by an actor.weights_encoding value ("float32", "bfloat16", "float16");
// INVALID_ARGUMENT naming the value otherwise.
absl::StatusOr<hanabi_sad::DType> WeightsEncodingOf(const std::string& name);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_WIRE_RUN_CONFIG_H_
