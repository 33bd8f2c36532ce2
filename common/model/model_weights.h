// Network weights on the wire: every named parameter of an R2d2Net as a float32 tensor,
// versioned and split into chunks under a byte limit (the paper's network is about 18 MB).
// The learner exports and the actor imports; a mismatch in names or shapes (weights of another
// game or architecture) is refused, naming the first difference.
#ifndef HANABI_SAD_COMMON_MODEL_MODEL_WEIGHTS_H_
#define HANABI_SAD_COMMON_MODEL_MODEL_WEIGHTS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/model/r2d2_net.h"
#include "proto/learner_service.grpc.pb.h"

namespace hanabi {

// The network's parameters, copied to the CPU.
std::vector<hanabi_sad::NamedTensor> ExportWeights(R2d2Net& net);

// `weights` (float32) in `encoding`: a copy with each tensor rounded to bfloat16 or float16
// (round to nearest even, as torch's conversion), or the float32 tensors themselves.
// INVALID_ARGUMENT for another dtype.
absl::StatusOr<std::vector<hanabi_sad::NamedTensor>> EncodeWeights(
    const std::vector<hanabi_sad::NamedTensor>& weights, hanabi_sad::DType encoding);

// OK when every value of `weights` (float32, bfloat16 or float16 bytes) is finite;
// FAILED_PRECONDITION naming the first tensor holding a NaN or an infinity otherwise. A
// diverged learner's weights would make every actor's Q-values NaN, so they are refused on
// both sides: the learner never publishes them, the actor never takes them.
absl::Status CheckWeightsFinite(absl::Span<const hanabi_sad::NamedTensor> weights);

// Loads `weights` (float32, bfloat16 or float16: converted to the network's float32) into
// `net` (on its device). FAILED_PRECONDITION naming the tensor when a name is missing or
// unknown, a shape, dtype or byte count differs, or a value is not finite; nothing is changed
// then.
absl::Status ImportWeights(absl::Span<const hanabi_sad::NamedTensor> weights, R2d2Net& net);

// Splits versioned weights into chunks of at most about `max_chunk_bytes` (a tensor larger than
// that gets a chunk of its own). The first chunk carries the version, the learner's update
// count and the tensor count.
std::vector<hanabi_sad::WeightsChunk> ChunkWeights(int64_t version, int64_t updates,
                                                   std::vector<hanabi_sad::NamedTensor> weights,
                                                   int64_t max_chunk_bytes);

struct VersionedWeights {
  int64_t version = -1;
  int64_t updates = 0;  // the learner's update count when it published them
  std::vector<hanabi_sad::NamedTensor> tensors;
  uint64_t incarnation = 0;  // the publishing learner process's random id
};

// Joins the chunks of one GetWeights stream. INVALID_ARGUMENT when the count in the first
// chunk does not match what arrived.
absl::StatusOr<VersionedWeights> AssembleWeights(absl::Span<const hanabi_sad::WeightsChunk> chunks);

// The trailing metadata of every GetWeights answer: the learner's newest version, also when it
// sends nothing, so that an actor learns how far behind it is from the call it makes anyway
// (before, a GetStatus a second from every actor, each answer listing every actor: N^2 work).
inline constexpr char kNewestWeightsVersionMetadata[] = "hanabi-newest-weights-version";

// Asks a learner (LearnerService.GetWeights) for weights newer than `request.have_version`
// (or any, from a learner of another incarnation): nullopt when there is nothing newer.
// `newest_version` (when given) receives the learner's newest version from the answer's
// trailing metadata (-1 when it sent none).
// A failed call keeps gRPC's code and message (common/grpc_support.h: IsRetryable tells a
// learner that is away from one that refuses the call); DATA_LOSS for chunks that do not make
// whole weights (worth asking again). `context` (optional, with its deadline set by the
// caller) lets another thread cancel the call; without one the call has a 30 s deadline.
absl::StatusOr<std::optional<VersionedWeights>> PullWeights(
    hanabi_sad::LearnerService::Stub& stub, const hanabi_sad::GetWeightsRequest& request,
    grpc::ClientContext* context = nullptr, int64_t* newest_version = nullptr);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_MODEL_WEIGHTS_H_
