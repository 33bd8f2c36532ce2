#include "common/wire/episode_validator.h"

#include <cmath>
#include <cstring>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/protobuf/message.h"
#include "google/protobuf/unknown_field_set.h"

namespace hanabi {
namespace {

using hanabi_sad::DType;
using hanabi_sad::Tensor;

int ElementSize(DType dtype) {
  switch (dtype) {
    case hanabi_sad::DTYPE_FLOAT32:
    case hanabi_sad::DTYPE_INT32:
      return 4;
    case hanabi_sad::DTYPE_UINT8:
      return 1;
    case hanabi_sad::DTYPE_UINT64:
      return 8;
    default:
      return 0;
  }
}

absl::Status Reject(std::string* reason, absl::string_view name, absl::string_view message) {
  if (reason != nullptr) *reason = std::string(name);
  return absl::InvalidArgumentError(absl::StrCat("episode ", name, ": ", message));
}

absl::Status CheckTensor(const Tensor& t, absl::string_view name, DType dtype,
                         const std::vector<int64_t>& shape, std::string* reason) {
  if (t.dtype() != dtype) {
    return Reject(reason, name,
                  absl::StrCat("dtype ", hanabi_sad::DType_Name(t.dtype()), ", expected ",
                               hanabi_sad::DType_Name(dtype)));
  }
  const std::vector<int64_t> got(t.shape().begin(), t.shape().end());
  if (got != shape) {
    return Reject(reason, name,
                  absl::StrCat("shape [", absl::StrJoin(got, ", "), "], expected [",
                               absl::StrJoin(shape, ", "), "]"));
  }
  int64_t elements = 1;
  for (int64_t d : shape) elements *= d;
  const int64_t bytes = elements * ElementSize(dtype);
  if (static_cast<int64_t>(t.data().size()) != bytes) {
    return Reject(reason, name, absl::StrCat(t.data().size(), " data bytes, expected ", bytes));
  }
  return absl::OkStatus();
}

bool Unknown(const google::protobuf::Message& m) {
  return !m.GetReflection()->GetUnknownFields(m).empty();
}

// Whether the episode or a tensor in it holds fields this build does not know; names the first.
bool HasUnknownFields(const hanabi_sad::Episode& e, std::string* where) {
  if (Unknown(e)) {
    *where = "the episode";
    return true;
  }
  for (const auto& [name, tensor] :
       {std::pair<const char*, const Tensor*>{"observations", &e.observations()},
        {"legal_masks", &e.legal_masks()},
        {"actions", &e.actions()},
        {"greedy_actions", &e.greedy_actions()},
        {"aux_targets", &e.aux_targets()},
        {"rewards", &e.rewards()}}) {
    if (Unknown(*tensor)) {
      *where = name;
      return true;
    }
  }
  return false;
}

}  // namespace

int64_t MaxEpisodeBytes(const GameShape& shape) {
  const int64_t cells = int64_t{shape.max_episode_length} * shape.seats_per_sequence;
  const int64_t data = cells * (8 * int64_t{shape.packed_words} + 8 + 1 + 1 + shape.aux_slots) +
                       4 * int64_t{shape.max_episode_length};
  // Each tensor's tag, length, dtype and shape, the scalars and the id: far less than this.
  return data + static_cast<int64_t>(kMaxActorIdBytes) + 4096;
}

absl::Status ValidateEpisode(const hanabi_sad::Episode& e, const GameShape& shape,
                             std::string* reason) {
  // The cheap bounds first: size, unknown fields, the id.
  if (const int64_t bytes = static_cast<int64_t>(e.ByteSizeLong());
      bytes > MaxEpisodeBytes(shape)) {
    return Reject(reason, "episode_bytes",
                  absl::StrCat(bytes, " bytes; an episode of this run's game takes at most ",
                               MaxEpisodeBytes(shape)));
  }
  if (std::string where; HasUnknownFields(e, &where)) {
    return Reject(reason, "unknown_fields",
                  absl::StrCat(where,
                               " holds fields this replay server does not know (a client built "
                               "from another version of proto/episode.proto?)"));
  }
  if (e.actor_id().empty()) return Reject(reason, "actor_id", "must be set");
  if (e.actor_id().size() > kMaxActorIdBytes) {
    return Reject(reason, "actor_id",
                  absl::StrCat(e.actor_id().size(), " bytes; at most ", kMaxActorIdBytes));
  }
  if (e.num_players() != shape.seats_per_sequence) {
    return Reject(
        reason, "num_players",
        absl::StrCat(e.num_players(), " seats, the run's entries hold ", shape.seats_per_sequence,
                     shape.seats_per_sequence < shape.num_players ? " (IQL stores seat sequences)"
                                                                  : " (every player of the game)"));
  }
  if (e.seat() < 0 || e.seat() >= shape.num_players ||
      (shape.seats_per_sequence == shape.num_players && e.seat() != 0)) {
    return Reject(reason, "seat",
                  absl::StrCat("seat ", e.seat(), " for an entry of ", e.num_players(),
                               " seats of a ", shape.num_players, "-player game"));
  }
  const int64_t t = e.num_steps();
  if (t < 1 || t > shape.max_episode_length) {
    return Reject(reason, "num_steps",
                  absl::StrCat(t, " steps, expected 1 to ", shape.max_episode_length));
  }
  const int64_t p = shape.seats_per_sequence;
  if (auto s = CheckTensor(e.observations(), "observations", hanabi_sad::DTYPE_UINT64,
                           {t, p, shape.packed_words}, reason);
      !s.ok()) {
    return s;
  }
  if (auto s =
          CheckTensor(e.legal_masks(), "legal_masks", hanabi_sad::DTYPE_UINT64, {t, p}, reason);
      !s.ok()) {
    return s;
  }
  for (const auto& [name, tensor] : {std::pair<const char*, const Tensor*>{"actions", &e.actions()},
                                     {"greedy_actions", &e.greedy_actions()}}) {
    if (auto s = CheckTensor(*tensor, name, hanabi_sad::DTYPE_UINT8, {t, p}, reason); !s.ok()) {
      return s;
    }
    const std::string& data = tensor->data();
    for (size_t i = 0; i < data.size(); ++i) {
      const int action = static_cast<uint8_t>(data[i]);
      if (action >= shape.num_actions) {
        return Reject(reason, name,
                      absl::StrCat("action id ", action, " at step ", i / p, " seat ", i % p,
                                   "; the game has ", shape.num_actions, " actions"));
      }
    }
  }
  // Executed actions must be legal where they were taken.
  {
    const std::string& masks = e.legal_masks().data();
    const std::string& actions = e.actions().data();
    for (int64_t i = 0; i < t * p; ++i) {
      uint64_t mask;
      std::memcpy(&mask, masks.data() + 8 * i, sizeof(mask));
      const int action = static_cast<uint8_t>(actions[i]);
      if (!((mask >> action) & 1)) {
        return Reject(reason, "actions",
                      absl::StrCat("action ", action, " at step ", i / p, " seat ", i % p,
                                   " is not in that step's legal mask"));
      }
    }
  }
  if (shape.aux_slots > 0) {
    if (auto s = CheckTensor(e.aux_targets(), "aux_targets", hanabi_sad::DTYPE_UINT8,
                             {t, p, shape.aux_slots}, reason);
        !s.ok()) {
      return s;
    }
    for (char c : e.aux_targets().data()) {
      if (static_cast<uint8_t>(c) > 3) {
        return Reject(reason, "aux_targets",
                      "values must be 0-3 (playable, discardable, "
                      "unknown, empty)");
      }
    }
  } else if (e.aux_targets().shape_size() > 0) {
    return Reject(reason, "aux_targets", "the run's game has no auxiliary targets");
  }
  if (auto s = CheckTensor(e.rewards(), "rewards", hanabi_sad::DTYPE_FLOAT32, {t}, reason);
      !s.ok()) {
    return s;
  }
  // A game pays at most its maximum score, and a lost or cut-off game takes back what it paid:
  // no step's reward and no episode's total can pass it. A finite but huge reward would make
  // the TD error, the loss and so every weight of the learner non-finite.
  double total = 0;
  for (int64_t i = 0; i < t; ++i) {
    float r;
    std::memcpy(&r, e.rewards().data().data() + 4 * i, sizeof(r));
    if (!std::isfinite(r))
      return Reject(reason, "rewards", absl::StrCat("step ", i, " is not finite"));
    if (std::abs(r) > shape.max_score) {
      return Reject(reason, "rewards",
                    absl::StrCat("step ", i, " pays ", r, "; the game's rewards are within +/- ",
                                 shape.max_score, " (its maximum score)"));
    }
    total += r;
  }
  if (std::abs(total) > shape.max_score + 1e-3) {
    return Reject(reason, "rewards",
                  absl::StrCat("the steps pay ", total, " in all; a game pays at most ",
                               shape.max_score, " (its maximum score)"));
  }
  if (!std::isfinite(e.initial_priority()) || e.initial_priority() < 0 ||
      e.initial_priority() > kMaxPriority) {
    return Reject(reason, "initial_priority",
                  absl::StrCat(e.initial_priority(), "; must be within [0, ", kMaxPriority, "]"));
  }
  return absl::OkStatus();
}

}  // namespace hanabi
