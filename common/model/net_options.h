// The network and device a run config describes, shared by the learner, the actor and the
// evaluation tool so they always build the same network.
#ifndef HANABI_SAD_COMMON_MODEL_NET_OPTIONS_H_
#define HANABI_SAD_COMMON_MODEL_NET_OPTIONS_H_

#include <string>

#include "absl/status/statusor.h"
#include "common/model/r2d2_net.h"
#include "proto/run_config.pb.h"
#include "torch/torch.h"

namespace hanabi {

// The network of the config's game, model and method (the auxiliary head for SAD_AUX only).
// INVALID_ARGUMENT for a game or model the network cannot take.
absl::StatusOr<R2d2Options> NetOptionsFor(const hanabi_sad::RunConfig& config);

// The LibTorch device named `name` ("cpu", "cuda", "cuda:N"); `field` names the config field
// in errors. UNAVAILABLE for a CUDA device this build or machine cannot use.
absl::StatusOr<torch::Device> DeviceFor(const std::string& name, const std::string& field);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_NET_OPTIONS_H_
