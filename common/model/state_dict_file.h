// PyTorch state-dict files, as `torch.save(module.state_dict(), path)` writes them: the zip
// container (PyTorch >= 1.6) holding `data.pkl`, a protocol-2 pickle of an OrderedDict from
// name to tensor, and one `data/<key>` record per tensor storage. This is the format of the
// reference SAD code's agents (`*.pthw`).
//
// LibTorch's own torch::pickle_load cannot read these files: its unpickler turns every
// collections.OrderedDict into None (it expects one only as a tensor's backward hooks), and a
// state dict is one (pytorch/pytorch#100741, fixed after 1.13). So the pickle is read here by a
// small unpickler that knows exactly the opcodes and globals torch.save writes for a state
// dict of tensors, and refuses anything else (any other global is an error, never a call:
// loading runs no code from the file).
#ifndef HANABI_SAD_COMMON_MODEL_STATE_DICT_FILE_H_
#define HANABI_SAD_COMMON_MODEL_STATE_DICT_FILE_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "torch/torch.h"

namespace hanabi {

// Named float32 tensors, in the file's order.
using StateDict = std::vector<std::pair<std::string, torch::Tensor>>;

// Reads a state-dict file. NOT_FOUND when it does not exist; INVALID_ARGUMENT naming what is
// wrong when it is not a zip-format state dict of float32 tensors (a legacy pre-1.6 file, a
// TorchScript archive, a pickle with other objects, a truncated or inconsistent record).
// Tensors are contiguous CPU copies.
absl::StatusOr<StateDict> ReadStateDict(const std::string& path);

// Writes `tensors` (float32, any device) in the same format, as an OrderedDict with the
// `_metadata` attribute torch.save gives a state dict (`module_versions`: each module prefix's
// version, every one 1, as the reference's nn.Linear and nn.LSTM have; the root "" is added),
// so that torch.load gives what `state_dict()` would. The archive's folder is the file's stem,
// as torch.save names it. Written to a temporary file renamed into place.
absl::Status WriteStateDict(const std::string& path, const StateDict& tensors,
                            const std::vector<std::string>& module_prefixes);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_STATE_DICT_FILE_H_
