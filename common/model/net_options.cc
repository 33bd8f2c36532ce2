#include "common/model/net_options.h"

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/model/torch_error.h"
#include "common/wire/run_config.h"

namespace hanabi {

absl::StatusOr<R2d2Options> NetOptionsFor(const hanabi_sad::RunConfig& config) {
  ASSIGN_OR_RETURN(auto shape, ShapeOf(config.game()));
  R2d2Options options;
  options.observation_size = shape.observation_size;
  options.num_actions = shape.num_actions;
  options.tabular = config.model().tabular();
  // A table has no hidden layers; a one-unit state keeps the interface without the cost.
  options.hidden_size = options.tabular ? 1 : config.model().hidden_size();
  options.lstm_layers = options.tabular ? 1 : config.model().lstm_layers();
  options.fc_layers = options.tabular ? 1 : config.model().fc_layers();
  options.skip_connect = !options.tabular && config.model().skip_connect();
  options.aux_slots =
      config.learner().method() == hanabi_sad::LearnerConfig::SAD_AUX || config.model().aux_head()
          ? shape.aux_slots
          : 0;
  RETURN_IF_ERROR(options.Validate());
  return options;
}

absl::StatusOr<torch::Device> DeviceFor(const std::string& name, const std::string& field) {
  // LibTorch reports an unknown or unavailable device by exception.
  try {
    torch::Device device(name);
    if (device.is_cuda() && !torch::cuda::is_available()) {
      return absl::UnavailableError(absl::StrCat(
          field, " is ", name,
          " but this build's LibTorch has no usable CUDA device; build against a CUDA LibTorch "
          "(docs/running.md: a CUDA build) or use cpu"));
    }
    return device;
  } catch (const std::exception& e) {
    return absl::UnavailableError(absl::StrCat(field, " ", name, ": ", TorchErrorMessage(e)));
  }
}

}  // namespace hanabi
