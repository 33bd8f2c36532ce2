// import_reference: a reference SAD agent (*.pthw, the state dict of its R2D2Net) as a
// checkpoint of this project, for evaluate and learner.init_from.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "learner/reference_agents.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(bool, skip_connect, false,
          "The agent adds its fully connected output to the LSTM's when acting, which its file "
          "cannot say (the reference takes it from the model's index: Other-Play models M3-M5 and "
          "M9-M11 have it).");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Imports a reference SAD agent (facebookresearch/hanabi_SAD: a .pthw file, as "
      "torch.save(online_net.state_dict()) writes it) as a checkpoint that evaluate and the "
      "learner (learner.init_from) take. The network's shape (hidden size, LSTM and fully "
      "connected layers, aux head) and its game (Hanabi-Full, 2-5 players, from the input size) "
      "come from the tensors.\n"
      "  import_reference IN.pthw OUT.pt [--skip_connect]");
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() != 3) {
    spdlog::error("import_reference takes IN.pthw and OUT.pt (see --help)");
    return 2;
  }
  auto result =
      hanabi::learner::ImportReference(args[1], args[2], absl::GetFlag(FLAGS_skip_connect));
  if (!result.ok()) {
    spdlog::error("{}", std::string(result.status().message()));
    return 1;
  }
  std::printf("%s\n", result->c_str());
  return 0;
}
