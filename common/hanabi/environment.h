// The seam between the games and the actor: one interface that Hanabi, the matrix game and the
// lever game implement, so actors step K games of any kind and batch their observations.
//
// Actions are 0..NumActions()-1; the last one is the no-op, the only legal action of a player
// who is not acting. Under Other-Play (game.shuffle_color) each player's actions, legal actions
// and observations are in its own permuted space, the one its network sees; the environment
// maps them to the real game. Every call writes into caller buffers of the documented size; there is
// one virtual call per observation, never per element. Rewards are shared by the team.
// An Environment is not thread-safe: each belongs to one actor thread.
#ifndef HANABI_SAD_COMMON_HANABI_ENVIRONMENT_H_
#define HANABI_SAD_COMMON_HANABI_ENVIRONMENT_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/types/span.h"

namespace hanabi {

class Environment {
 public:
  virtual ~Environment() = default;

  virtual int NumPlayers() const = 0;
  // Floats per player observation (WriteObservation).
  virtual int ObservationSize() const = 0;
  // Actions including the trailing no-op.
  virtual int NumActions() const = 0;
  int NoOpAction() const { return NumActions() - 1; }
  // 64-bit words of one packed observation (WritePackedObservation).
  virtual int PackedObservationWords() const = 0;
  // Floats of one player's auxiliary-task targets; 0 when the game has none.
  virtual int AuxTargetSize() const = 0;
  // Steps after which an episode is cut off; 0 for none.
  virtual int MaxEpisodeLength() const = 0;
  // The best score a game can reach (a "perfect" game).
  virtual int MaxScore() const = 0;

  // Starts the next episode, drawing from the environment's own random stream (seeded once at
  // creation and consumed across resets).
  virtual void Reset() = 0;
  // Applies the current player's `action` and records `greedy_action` (the action the acting
  // player's greedy policy chose; pass `action` when there is none) for teammates' greedy-action
  // input. INVALID_ARGUMENT when either is not legal for the current player or the episode has
  // ended; the environment is then unchanged.
  virtual absl::Status Step(int action, int greedy_action) = 0;

  virtual int CurrentPlayer() const = 0;
  // The team reward of the last step. An episode cut off at MaxEpisodeLength() scores as a lost
  // game: its last reward also takes back everything scored so far.
  virtual float Reward() const = 0;
  virtual bool Terminal() const = 0;
  // The episode's score so far (0 for a lost or cut-off game).
  virtual int Score() const = 0;
  virtual int StepCount() const = 0;
  virtual bool CutOff() const = 0;

  // `out` has ObservationSize() floats.
  virtual void WriteObservation(int player, absl::Span<float> out) const = 0;
  // Every player's observation, player p's at out[p * ObservationSize()]: one call per game
  // and step for an actor. The same floats as WriteObservation, maybe computed faster.
  virtual void WriteAllObservations(absl::Span<float> out) const {
    for (int p = 0; p < NumPlayers(); ++p) {
      WriteObservation(p, out.subspan(p * ObservationSize(), ObservationSize()));
    }
  }
  // `out` has NumActions() floats: 1 for legal, 0 otherwise.
  // Derived from LegalActions, the one definition of what is legal.
  void WriteLegalMask(int player, absl::Span<float> out) const {
    const uint64_t legal = LegalActions(player);
    for (int a = 0; a < NumActions(); ++a) out[a] = (legal >> a) & 1 ? 1.0f : 0.0f;
  }
  // The legal actions as a bit set (bit a = action a); never empty.
  virtual uint64_t LegalActions(int player) const = 0;
  // `out` has PackedObservationWords() words; UnpackObservation turns them back into exactly
  // what WriteObservation writes.
  virtual void WritePackedObservation(int player, absl::Span<uint64_t> out) const = 0;
  virtual void UnpackObservation(absl::Span<const uint64_t> packed,
                                 absl::Span<float> out) const = 0;
  // `out` has AuxTargetSize() floats.
  virtual void WriteAuxTargets(int player, absl::Span<float> out) const = 0;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_ENVIRONMENT_H_
