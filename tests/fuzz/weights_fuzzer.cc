// Fuzzes the actor's weights importer: the input is one WeightsChunk message (a whole
// GetWeights stream in one chunk), assembled and imported into each FuzzGames network. An
// import that succeeds must leave the network holding exactly the tensors it was given: every
// parameter set, none from another tensor.
#include <cstdint>
#include <cstring>
#include <map>
#include <vector>

#include "common/model/model_weights.h"
#include "common/model/net_options.h"
#include "tests/fuzz/fuzz_support.h"

namespace hanabi::fuzz {
namespace {

std::vector<R2d2Net>& Nets() {
  static auto* nets = [] {
    auto* out = new std::vector<R2d2Net>();
    for (const FuzzGame& game : FuzzGames()) {
      auto options = NetOptionsFor(game.config);
      CheckOk(options.status(), game.name);
      auto net = CreateR2d2Net(*options);
      CheckOk(net.status(), game.name);
      out->push_back(*net);
    }
    return out;
  }();
  return *nets;
}

void Run(const uint8_t* data, size_t size) {
  hanabi_sad::WeightsChunk chunk;
  if (!chunk.ParseFromArray(data, static_cast<int>(size))) return;
  auto weights = AssembleWeights({chunk});
  if (!weights.ok()) return;
  for (R2d2Net& net : Nets()) {
    if (!ImportWeights(weights->tensors, net).ok()) continue;
    std::map<std::string, std::string> given;
    for (const hanabi_sad::NamedTensor& t : weights->tensors) given[t.name()] = t.tensor().data();
    for (const hanabi_sad::NamedTensor& t : ExportWeights(net)) {
      auto it = given.find(t.name());
      Check(it != given.end(), "imported weights left parameter '" + t.name() + "' unset");
      Check(it->second == t.tensor().data(),
            "parameter '" + t.name() + "' holds other values than the weights gave it");
    }
  }
}

}  // namespace
}  // namespace hanabi::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hanabi::fuzz::Run(data, size);
  return 0;
}
