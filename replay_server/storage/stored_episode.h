// How the replay server holds an episode in memory: the packed observations delta-coded
// (each seat's observation XOR its previous one, only the non-zero words kept, behind a bit
// mask of which words those are) and everything else as the parsed message. Consecutive
// observations differ in a few words, so this is about a third of the wire size; coding and
// decoding are plain word operations.
#ifndef HANABI_SAD_REPLAY_SERVER_STORED_EPISODE_H_
#define HANABI_SAD_REPLAY_SERVER_STORED_EPISODE_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "proto/episode.pb.h"

namespace hanabi::replay {

struct StoredEpisode {
  hanabi_sad::Episode rest;  // the episode with observations.data cleared
  std::string observations;  // the delta code
  int64_t bytes = 0;         // approximate memory held

  // Compacts a validated episode (observations uint64 [T, P, W]).
  static std::shared_ptr<const StoredEpisode> Compact(hanabi_sad::Episode episode);
  // Writes the original episode into `out`.
  void Expand(hanabi_sad::Episode* out) const;

  // The stored form as bytes (for checkpoints) and back. Parse: DATA_LOSS for bytes that are
  // not a stored episode.
  std::string Serialize() const;
  static absl::StatusOr<std::shared_ptr<const StoredEpisode>> Parse(const std::string& bytes);
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_STORED_EPISODE_H_
