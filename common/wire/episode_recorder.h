// Records an episode, step by step, into the wire form the replay server stores
// (proto/episode.proto): every seat's packed observation, legal mask, executed and greedy
// action and auxiliary targets, and the rewards. The actor keeps one per game.
#ifndef HANABI_SAD_COMMON_WIRE_EPISODE_RECORDER_H_
#define HANABI_SAD_COMMON_WIRE_EPISODE_RECORDER_H_

#include <cstdint>
#include <string>
#include <vector>

#include "common/hanabi/environment.h"
#include "proto/episode.pb.h"

namespace hanabi {

class EpisodeRecorder {
 public:
  // `env` must outlive the recorder.
  explicit EpisodeRecorder(const Environment* env);

  // Starts a new episode (after env->Reset()).
  void Begin();
  // Records the observations and masks of the state before a step, and the step's executed
  // and greedy action of the acting seat (the others take the no-op). Call before env->Step.
  void RecordStep(int action, int greedy_action);
  // Records the reward of the step just taken (call after env->Step).
  void RecordReward(float reward);
  int num_steps() const { return steps_; }

  // The finished episode. Clears the recorder for the next Begin().
  hanabi_sad::Episode Finish(const std::string& actor_id, uint64_t sequence, float initial_priority,
                             int score, float epsilon, int64_t weights_version);

 private:
  const Environment* env_;
  int steps_ = 0;
  std::vector<uint64_t> observations_;
  std::vector<uint64_t> legal_;
  std::vector<uint8_t> actions_;
  std::vector<uint8_t> greedy_;
  std::vector<uint8_t> aux_;
  std::vector<float> rewards_;
  std::vector<float> aux_floats_;
};

// Seat `seat`'s view of a whole episode: a seat sequence (num_players = 1, `seat` set), IQL's
// unit of data. The identity and priority fields are copied; callers set their own.
hanabi_sad::Episode SeatSequence(const hanabi_sad::Episode& episode, int seat);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_WIRE_EPISODE_RECORDER_H_
