#include "replay_server/storage/stored_episode.h"

#include <cstring>
#include <vector>

#include "absl/strings/str_cat.h"

namespace hanabi::replay {
namespace {

// Memory of a message besides its tensors' bytes (string headers, the object itself).
constexpr int64_t kOverhead = 400;

// The change mask of a record is one uint64: at most 64 words per observation (every game's
// packed observation is well under that; the validator admits only the run's game's).
constexpr int64_t kMaxWords = 64;

int64_t Words(const hanabi_sad::Tensor& t) { return t.shape_size() == 3 ? t.shape(2) : 0; }

}  // namespace

std::shared_ptr<const StoredEpisode> StoredEpisode::Compact(hanabi_sad::Episode episode) {
  auto stored = std::make_shared<StoredEpisode>();
  const hanabi_sad::Tensor& obs = episode.observations();
  const int64_t w = Words(obs);
  const int64_t records = w > 0 ? static_cast<int64_t>(obs.data().size()) / (8 * w) : 0;
  const int64_t players = obs.shape_size() == 3 ? obs.shape(1) : 1;
  const int mask_bytes = static_cast<int>((w + 7) / 8);
  std::string& code = stored->observations;
  code.reserve(obs.data().size() / 2);
  std::vector<uint64_t> current(w);
  std::vector<uint64_t> previous(static_cast<size_t>(players * w), 0);
  for (int64_t r = 0; r < records; ++r) {
    std::memcpy(current.data(), obs.data().data() + 8 * r * w, 8 * w);
    uint64_t* prev = previous.data() + (r % players) * w;
    uint64_t mask = 0;
    for (int64_t i = 0; i < w; ++i) mask |= uint64_t{(current[i] ^ prev[i]) != 0} << i;
    code.append(reinterpret_cast<const char*>(&mask), mask_bytes);
    for (int64_t i = 0; i < w; ++i) {
      const uint64_t delta = current[i] ^ prev[i];
      if (delta != 0) code.append(reinterpret_cast<const char*>(&delta), 8);
      prev[i] = current[i];
    }
  }
  code.shrink_to_fit();
  std::string().swap(*episode.mutable_observations()->mutable_data());  // free, not just clear
  stored->rest = std::move(episode);
  stored->bytes = static_cast<int64_t>(stored->rest.SpaceUsedLong()) +
                  static_cast<int64_t>(code.capacity()) + kOverhead;
  return stored;
}

void StoredEpisode::Expand(hanabi_sad::Episode* out) const {
  *out = rest;
  const hanabi_sad::Tensor& obs = rest.observations();
  const int64_t w = Words(obs);
  if (w == 0) return;
  const int64_t players = obs.shape(1);
  const int64_t records = obs.shape(0) * players;
  const int mask_bytes = static_cast<int>((w + 7) / 8);
  std::string* data = out->mutable_observations()->mutable_data();
  data->resize(static_cast<size_t>(8 * records * w));
  uint64_t* words = reinterpret_cast<uint64_t*>(data->data());
  const char* in = observations.data();
  for (int64_t r = 0; r < records; ++r) {
    uint64_t mask = 0;
    std::memcpy(&mask, in, mask_bytes);
    in += mask_bytes;
    uint64_t* row = words + r * w;
    const uint64_t* prev = r >= players ? words + (r - players) * w : nullptr;
    for (int64_t i = 0; i < w; ++i) {
      uint64_t delta = 0;
      if ((mask >> i) & 1) {
        std::memcpy(&delta, in, 8);
        in += 8;
      }
      row[i] = (prev != nullptr ? prev[i] : 0) ^ delta;
    }
  }
}

std::string StoredEpisode::Serialize() const {
  std::string rest_bytes = rest.SerializeAsString();
  std::string out;
  const uint32_t n = static_cast<uint32_t>(rest_bytes.size());
  out.append(reinterpret_cast<const char*>(&n), 4);
  out += rest_bytes;
  out += observations;
  return out;
}

absl::StatusOr<std::shared_ptr<const StoredEpisode>> StoredEpisode::Parse(
    const std::string& bytes) {
  uint32_t n = 0;
  if (bytes.size() < 4) return absl::DataLossError("stored episode too short");
  std::memcpy(&n, bytes.data(), 4);
  if (bytes.size() < 4 + static_cast<size_t>(n))
    return absl::DataLossError("stored episode cut short");
  auto stored = std::make_shared<StoredEpisode>();
  if (!stored->rest.ParseFromArray(bytes.data() + 4, static_cast<int>(n))) {
    return absl::DataLossError("stored episode does not parse");
  }
  stored->observations = bytes.substr(4 + n);
  // The code must describe exactly the episode's observations.
  const hanabi_sad::Tensor& obs = stored->rest.observations();
  const int64_t w = Words(obs);
  if (w > 0) {
    // A record is at least its mask's bytes, so a true shape has no more records than bytes.
    if (w > kMaxWords || obs.shape(0) < 0 || obs.shape(1) < 1 ||
        obs.shape(0) > static_cast<int64_t>(stored->observations.size()) / obs.shape(1)) {
      return absl::DataLossError(absl::StrCat("stored observations of an impossible shape [",
                                              obs.shape(0), ", ", obs.shape(1), ", ", w, "]"));
    }
    const int mask_bytes = static_cast<int>((w + 7) / 8);
    const int64_t records = obs.shape(0) * obs.shape(1);
    size_t at = 0;
    for (int64_t r = 0; r < records; ++r) {
      if (at + mask_bytes > stored->observations.size()) {
        return absl::DataLossError("stored observations cut short");
      }
      uint64_t mask = 0;
      std::memcpy(&mask, stored->observations.data() + at, mask_bytes);
      if (w < 64 && (mask >> w) != 0) return absl::DataLossError("stored observations malformed");
      at += mask_bytes + 8 * static_cast<size_t>(__builtin_popcountll(mask));
    }
    if (at != stored->observations.size())
      return absl::DataLossError("stored observations malformed");
  }
  stored->bytes = static_cast<int64_t>(stored->rest.SpaceUsedLong()) +
                  static_cast<int64_t>(stored->observations.capacity()) + kOverhead;
  return std::shared_ptr<const StoredEpisode>(std::move(stored));
}

}  // namespace hanabi::replay
