// The reference SAD code's agents (facebookresearch/hanabi_SAD: `*.pthw`, the state dict of its
// R2D2Net) and this project's checkpoints, both ways: import_reference and export_reference.
//
// The reference's network is this project's with other names: net.0 / net.2 are the fully
// connected layers (input, fc1), lstm the same LSTM (same parameter names and gate order),
// fc_v / fc_a the dueling heads (value, advantage) and pred the auxiliary card-status head
// (aux), which the reference's network always has. Its shape is read from the tensors as the
// reference's loaders read it (hidden size from fc_a, LSTM layers from the lstm keys, fully
// connected layers from the net keys); skip_connect leaves no trace in them and is given.
#ifndef HANABI_SAD_LEARNER_REFERENCE_AGENTS_H_
#define HANABI_SAD_LEARNER_REFERENCE_AGENTS_H_

#include <string>

#include "absl/status/statusor.h"
#include "common/model/r2d2_net.h"
#include "common/model/state_dict_file.h"
#include "proto/run_config.pb.h"

namespace hanabi::learner {

struct ReferenceShape {
  int64_t in_dim = 0;
  int64_t hid_dim = 0;
  int64_t out_dim = 0;
  int64_t num_lstm_layer = 0;
  int64_t num_fc_layer = 0;
  int64_t pred_dim = 0;  // the aux head's outputs (hand size x 3); 0: none
};

// The shape of a reference state dict; INVALID_ARGUMENT naming the tensor that fits no R2D2Net
// (a missing key, an unexpected one, a size that disagrees with the others).
absl::StatusOr<ReferenceShape> ShapeOfReference(const StateDict& tensors);

// The run config of an agent of that shape: the Hanabi-Full game (2 to 5 players) whose SAD
// observation, or failing that belief observation (SAD's without the greedy-action block), has
// in_dim values and out_dim actions; the method SAD (VDN with the greedy-action input) or VDN;
// the model's sizes. INVALID_ARGUMENT naming the sizes
// found and those each game has when none fits.
absl::StatusOr<hanabi_sad::RunConfig> ConfigForReference(const ReferenceShape& shape,
                                                         bool skip_connect);

// The network of `options` holding the state dict's tensors (which must fit it exactly).
absl::StatusOr<R2d2Net> NetFromReference(const StateDict& tensors, const R2d2Options& options);

// The state dict of `net` with the reference's names, in the order its files have. A network
// without an aux head gets one of zeros (`pred_dim` x hidden), as the reference's R2D2Net always
// has one and acting never reads it.
absl::StatusOr<StateDict> ReferenceFromNet(R2d2Net& net, int64_t pred_dim);
// The module prefixes of that state dict (for its _metadata).
std::vector<std::string> ReferenceModules(const R2d2Options& options);

// import_reference: the agent in `pthw` as a checkpoint at `out` (fresh optimizer, update 0) that
// evaluate and learner.init_from take. Returns a one-line description.
absl::StatusOr<std::string> ImportReference(const std::string& pthw, const std::string& out,
                                            bool skip_connect);
// export_reference: a checkpoint (file, or directory: its newest) as a `.pthw` the reference's
// utils.load_weight loads into its R2D2Net. Returns a one-line description, including how to
// build that R2D2Net (the reference's constructor call).
absl::StatusOr<std::string> ExportReference(const std::string& checkpoint, const std::string& out);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_REFERENCE_AGENTS_H_
