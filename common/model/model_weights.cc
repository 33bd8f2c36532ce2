#include "common/model/model_weights.h"

#include <cstring>
#include <optional>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"
#include "common/rpc/grpc_support.h"
#include "grpcpp/grpcpp.h"

namespace hanabi {
namespace {

std::string ShapeString(absl::Span<const int64_t> shape) {
  return absl::StrCat("[", absl::StrJoin(shape, ", "), "]");
}

// The torch dtype and bytes per element of a weights dtype on the wire; nullopt for others.
std::optional<std::pair<torch::Dtype, int>> WireType(hanabi_sad::DType dtype) {
  switch (dtype) {
    case hanabi_sad::DTYPE_FLOAT32:
      return std::make_pair(torch::kFloat32, 4);
    case hanabi_sad::DTYPE_BFLOAT16:
      return std::make_pair(torch::kBFloat16, 2);
    case hanabi_sad::DTYPE_FLOAT16:
      return std::make_pair(torch::kFloat16, 2);
    default:
      return std::nullopt;
  }
}

// Whether `bytes` holds a NaN or an infinity among its values of `width` bytes (4: float32,
// 2: bfloat16 or float16), whose exponent field is `exponent_mask` (all ones: not finite).
template <typename Bits>
bool HoldsNonFinite(const std::string& bytes, Bits exponent_mask) {
  const size_t n = bytes.size() / sizeof(Bits);
  for (size_t i = 0; i < n; ++i) {
    Bits value;
    std::memcpy(&value, bytes.data() + i * sizeof(Bits), sizeof(Bits));
    if ((value & exponent_mask) == exponent_mask) return true;
  }
  return false;
}

}  // namespace

absl::Status CheckWeightsFinite(absl::Span<const hanabi_sad::NamedTensor> weights) {
  for (const hanabi_sad::NamedTensor& w : weights) {
    const std::string& data = w.tensor().data();
    bool bad = false;
    switch (w.tensor().dtype()) {
      case hanabi_sad::DTYPE_FLOAT32:
        bad = HoldsNonFinite<uint32_t>(data, 0x7f800000u);
        break;
      case hanabi_sad::DTYPE_BFLOAT16:
        bad = HoldsNonFinite<uint16_t>(data, 0x7f80u);
        break;
      case hanabi_sad::DTYPE_FLOAT16:
        bad = HoldsNonFinite<uint16_t>(data, 0x7c00u);
        break;
      default:
        break;  // not a weights dtype: ImportWeights refuses it by its byte count
    }
    if (bad) {
      return absl::FailedPreconditionError(absl::StrCat(
          "tensor '", w.name(), "' holds values that are not finite (NaN or infinite)"));
    }
  }
  return absl::OkStatus();
}

std::vector<hanabi_sad::NamedTensor> ExportWeights(R2d2Net& net) {
  torch::NoGradGuard no_grad;
  std::vector<hanabi_sad::NamedTensor> out;
  for (const auto& item : net->named_parameters()) {
    const torch::Tensor t = item.value().detach().to(torch::kCPU, torch::kFloat32).contiguous();
    hanabi_sad::NamedTensor named;
    named.set_name(item.key());
    hanabi_sad::Tensor* wire = named.mutable_tensor();
    wire->set_dtype(hanabi_sad::DTYPE_FLOAT32);
    for (int64_t d : t.sizes()) wire->add_shape(d);
    wire->set_data(t.data_ptr<float>(), t.numel() * sizeof(float));
    out.push_back(std::move(named));
  }
  return out;
}

absl::StatusOr<std::vector<hanabi_sad::NamedTensor>> EncodeWeights(
    const std::vector<hanabi_sad::NamedTensor>& weights, hanabi_sad::DType encoding) {
  if (encoding == hanabi_sad::DTYPE_UNSPECIFIED) encoding = hanabi_sad::DTYPE_FLOAT32;
  const auto wire = WireType(encoding);
  if (!wire) {
    return absl::InvalidArgumentError(
        absl::StrCat("weights encoding ", hanabi_sad::DType_Name(encoding),
                     " is none of DTYPE_FLOAT32, DTYPE_BFLOAT16 and DTYPE_FLOAT16"));
  }
  if (encoding == hanabi_sad::DTYPE_FLOAT32) return weights;
  std::vector<hanabi_sad::NamedTensor> out;
  out.reserve(weights.size());
  for (const hanabi_sad::NamedTensor& w : weights) {
    const std::vector<int64_t> shape(w.tensor().shape().begin(), w.tensor().shape().end());
    const torch::Tensor encoded =
        torch::from_blob(const_cast<char*>(w.tensor().data().data()), shape, torch::kFloat32)
            .to(wire->first)
            .contiguous();
    hanabi_sad::NamedTensor named;
    named.set_name(w.name());
    named.mutable_tensor()->set_dtype(encoding);
    *named.mutable_tensor()->mutable_shape() = w.tensor().shape();
    named.mutable_tensor()->set_data(encoded.data_ptr(), encoded.numel() * wire->second);
    out.push_back(std::move(named));
  }
  return out;
}

absl::Status ImportWeights(absl::Span<const hanabi_sad::NamedTensor> weights, R2d2Net& net) {
  auto params = net->named_parameters();
  if (weights.size() != params.size()) {
    return absl::FailedPreconditionError(absl::StrCat("the weights hold ", weights.size(),
                                                      " tensors, this network has ", params.size(),
                                                      " (another architecture or game?)"));
  }
  // Check everything before changing anything. As many tensors as parameters, each known and
  // none twice, means every parameter is set.
  absl::flat_hash_set<std::string> seen;
  for (const hanabi_sad::NamedTensor& w : weights) {
    const torch::Tensor* p = params.find(w.name());
    if (p == nullptr) {
      return absl::FailedPreconditionError(
          absl::StrCat("the weights hold tensor '", w.name(), "', which this network lacks"));
    }
    if (!seen.insert(w.name()).second) {
      return absl::FailedPreconditionError(
          absl::StrCat("the weights hold tensor '", w.name(), "' twice"));
    }
    const std::vector<int64_t> shape(w.tensor().shape().begin(), w.tensor().shape().end());
    const std::vector<int64_t> mine(p->sizes().begin(), p->sizes().end());
    if (shape != mine) {
      return absl::FailedPreconditionError(
          absl::StrCat("tensor '", w.name(), "' is ", ShapeString(shape), " in the weights but ",
                       ShapeString(mine), " in this network (another architecture or game?)"));
    }
    const auto wire = WireType(w.tensor().dtype());
    if (!wire || static_cast<int64_t>(w.tensor().data().size()) != p->numel() * wire->second) {
      return absl::FailedPreconditionError(absl::StrCat(
          "tensor '", w.name(), "' holds ", w.tensor().data().size(), " bytes of ",
          hanabi_sad::DType_Name(w.tensor().dtype()), "; ", ShapeString(mine),
          " in float32, bfloat16 or float16 is ", p->numel() * 4, " or ", p->numel() * 2));
    }
  }
  RETURN_IF_ERROR(CheckWeightsFinite(weights));
  torch::NoGradGuard no_grad;
  for (const hanabi_sad::NamedTensor& w : weights) {
    torch::Tensor* p = params.find(w.name());
    const torch::Tensor cpu = torch::from_blob(const_cast<char*>(w.tensor().data().data()),
                                               p->sizes(), WireType(w.tensor().dtype())->first);
    p->copy_(cpu);  // converts to the parameter's float32
  }
  return absl::OkStatus();
}

std::vector<hanabi_sad::WeightsChunk> ChunkWeights(int64_t version, int64_t updates,
                                                   std::vector<hanabi_sad::NamedTensor> weights,
                                                   int64_t max_chunk_bytes) {
  std::vector<hanabi_sad::WeightsChunk> chunks(1);
  chunks[0].set_version(version);
  chunks[0].set_updates(updates);
  chunks[0].set_num_tensors(static_cast<int32_t>(weights.size()));
  int64_t bytes = 0;
  for (hanabi_sad::NamedTensor& w : weights) {
    const int64_t size = static_cast<int64_t>(w.tensor().data().size());
    if (bytes > 0 && bytes + size > max_chunk_bytes) {
      chunks.emplace_back();
      bytes = 0;
    }
    *chunks.back().add_tensors() = std::move(w);
    bytes += size;
  }
  return chunks;
}

absl::StatusOr<VersionedWeights> AssembleWeights(
    absl::Span<const hanabi_sad::WeightsChunk> chunks) {
  if (chunks.empty()) return absl::InvalidArgumentError("no weight chunks");
  VersionedWeights out;
  out.version = chunks[0].version();
  out.updates = chunks[0].updates();
  out.incarnation = chunks[0].incarnation();
  for (const auto& chunk : chunks) {
    for (const auto& t : chunk.tensors()) out.tensors.push_back(t);
  }
  if (static_cast<int>(out.tensors.size()) != chunks[0].num_tensors()) {
    return absl::InvalidArgumentError(absl::StrCat("weights of version ", out.version, " announce ",
                                                   chunks[0].num_tensors(), " tensors but ",
                                                   out.tensors.size(), " arrived"));
  }
  return out;
}

absl::StatusOr<std::optional<VersionedWeights>> PullWeights(
    hanabi_sad::LearnerService::Stub& stub, const hanabi_sad::GetWeightsRequest& request,
    grpc::ClientContext* context, int64_t* newest_version) {
  grpc::ClientContext own;
  if (context == nullptr) {
    own.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    context = &own;
  }
  auto reader = stub.GetWeights(context, request);
  std::vector<hanabi_sad::WeightsChunk> chunks;
  hanabi_sad::WeightsChunk chunk;
  while (reader->Read(&chunk)) chunks.push_back(std::move(chunk));
  if (const grpc::Status s = reader->Finish(); !s.ok()) return FromGrpcStatus(s, "GetWeights");
  if (newest_version != nullptr) {
    *newest_version = -1;
    const auto& trailing = context->GetServerTrailingMetadata();
    if (auto it = trailing.find(kNewestWeightsVersionMetadata); it != trailing.end()) {
      int64_t v = -1;
      if (absl::SimpleAtoi(absl::string_view(it->second.data(), it->second.size()), &v)) {
        *newest_version = v;
      }
    }
  }
  if (chunks.empty()) return std::nullopt;
  auto weights = AssembleWeights(chunks);
  if (!weights.ok()) {
    return absl::DataLossError(absl::StrCat("GetWeights: the chunks do not make whole weights: ",
                                            weights.status().message()));
  }
  return std::optional<VersionedWeights>(*std::move(weights));
}

}  // namespace hanabi
