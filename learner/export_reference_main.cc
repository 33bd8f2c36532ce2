// export_reference: a checkpoint of this project as a reference SAD agent (*.pthw).
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "learner/reference_agents.h"
#include "spdlog/spdlog.h"

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Exports a learner checkpoint (a file, or a checkpoint directory: its newest) as a .pthw "
      "file, the state dict of the reference SAD code's R2D2Net (facebookresearch/hanabi_SAD), "
      "which its utils.load_weight loads; prints the R2D2Agent call that builds the matching "
      "network.\n"
      "  export_reference CHECKPOINT OUT.pthw");
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() != 3) {
    spdlog::error("export_reference takes CHECKPOINT and OUT.pthw (see --help)");
    return 2;
  }
  auto result = hanabi::learner::ExportReference(args[1], args[2]);
  if (!result.ok()) {
    spdlog::error("{}", std::string(result.status().message()));
    return 1;
  }
  std::printf("%s\n", result->c_str());
  return 0;
}
