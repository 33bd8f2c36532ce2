#include "learner/reference_agents.h"

#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"
#include "common/model/net_options.h"
#include "common/wire/run_config.h"
#include "learner/checkpoints.h"
#include "learner/trainer.h"

namespace hanabi::learner {
namespace {

// This project's parameter name of each reference name, in the reference's file order.
std::vector<std::pair<std::string, std::string>> NameMap(int64_t fc_layers, int64_t lstm_layers,
                                                         bool pred) {
  std::vector<std::pair<std::string, std::string>> names = {{"net.0.weight", "input.weight"},
                                                            {"net.0.bias", "input.bias"}};
  for (int64_t k = 1; k < fc_layers; ++k) {
    names.push_back({absl::StrCat("net.", 2 * k, ".weight"), absl::StrCat("fc", k, ".weight")});
    names.push_back({absl::StrCat("net.", 2 * k, ".bias"), absl::StrCat("fc", k, ".bias")});
  }
  for (int64_t k = 0; k < lstm_layers; ++k) {
    for (const char* p : {"weight_ih_l", "weight_hh_l", "bias_ih_l", "bias_hh_l"}) {
      const std::string name = absl::StrCat("lstm.", p, k);
      names.push_back({name, name});
    }
  }
  names.push_back({"fc_v.weight", "value.weight"});
  names.push_back({"fc_v.bias", "value.bias"});
  names.push_back({"fc_a.weight", "advantage.weight"});
  names.push_back({"fc_a.bias", "advantage.bias"});
  if (pred) {
    names.push_back({"pred.weight", "aux.weight"});
    names.push_back({"pred.bias", "aux.bias"});
  }
  return names;
}

std::string Sizes(const torch::Tensor& t) {
  return absl::StrCat("[", absl::StrJoin(t.sizes(), ", "), "]");
}

using TensorsByName = std::map<std::string, torch::Tensor>;

absl::StatusOr<torch::Tensor> Need(const TensorsByName& by_name, const std::string& name) {
  auto it = by_name.find(name);
  if (it == by_name.end()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the file has no tensor '", name, "', which every R2D2Net has"));
  }
  return it->second;
}

// As the reference's loaders: sizes from fc_a and net.0, layers from the keys.
absl::StatusOr<ReferenceShape> ReadShape(const TensorsByName& by_name) {
  ReferenceShape shape;
  ASSIGN_OR_RETURN(const torch::Tensor fc_a, Need(by_name, "fc_a.weight"));
  ASSIGN_OR_RETURN(const torch::Tensor net0, Need(by_name, "net.0.weight"));
  if (fc_a.dim() != 2 || net0.dim() != 2) {
    return absl::InvalidArgumentError(absl::StrCat("fc_a.weight is ", Sizes(fc_a),
                                                   " and net.0.weight ", Sizes(net0),
                                                   "; both must be matrices"));
  }
  shape.hid_dim = fc_a.size(1);
  shape.out_dim = fc_a.size(0);
  shape.in_dim = net0.size(1);
  while (by_name.count(absl::StrCat("lstm.weight_ih_l", shape.num_lstm_layer))) {
    ++shape.num_lstm_layer;
  }
  while (by_name.count(absl::StrCat("net.", 2 * shape.num_fc_layer, ".weight"))) {
    ++shape.num_fc_layer;
  }
  if (shape.num_lstm_layer == 0) {
    return absl::InvalidArgumentError("the file has no LSTM (no lstm.weight_ih_l0)");
  }
  if (shape.num_fc_layer > 2) {
    return absl::InvalidArgumentError(absl::StrCat("the file has ", shape.num_fc_layer,
                                                   " fully connected layers; R2D2Net has 1 or 2"));
  }
  if (auto it = by_name.find("pred.weight"); it != by_name.end() && it->second.dim() == 2) {
    shape.pred_dim = it->second.size(0);
  }
  return shape;
}

// Every tensor the shape implies, with its size.
std::map<std::string, std::vector<int64_t>> ExpectedTensors(const ReferenceShape& shape) {
  const int64_t H = shape.hid_dim;
  std::map<std::string, std::vector<int64_t>> expected = {{"net.0.weight", {H, shape.in_dim}},
                                                          {"net.0.bias", {H}},
                                                          {"fc_v.weight", {1, H}},
                                                          {"fc_v.bias", {1}},
                                                          {"fc_a.weight", {shape.out_dim, H}},
                                                          {"fc_a.bias", {shape.out_dim}}};
  for (int64_t k = 1; k < shape.num_fc_layer; ++k) {
    expected[absl::StrCat("net.", 2 * k, ".weight")] = {H, H};
    expected[absl::StrCat("net.", 2 * k, ".bias")] = {H};
  }
  for (int64_t k = 0; k < shape.num_lstm_layer; ++k) {
    expected[absl::StrCat("lstm.weight_ih_l", k)] = {4 * H, H};
    expected[absl::StrCat("lstm.weight_hh_l", k)] = {4 * H, H};
    expected[absl::StrCat("lstm.bias_ih_l", k)] = {4 * H};
    expected[absl::StrCat("lstm.bias_hh_l", k)] = {4 * H};
  }
  if (shape.pred_dim > 0) {
    expected["pred.weight"] = {shape.pred_dim, H};
    expected["pred.bias"] = {shape.pred_dim};
  }
  return expected;
}

}  // namespace

absl::StatusOr<ReferenceShape> ShapeOfReference(const StateDict& tensors) {
  TensorsByName by_name;
  for (const auto& [name, t] : tensors) by_name[name] = t;
  ASSIGN_OR_RETURN(const ReferenceShape shape, ReadShape(by_name));
  // The tensors the shape implies, with their sizes; nothing else.
  const auto expected = ExpectedTensors(shape);
  for (const auto& [name, sizes] : expected) {
    ASSIGN_OR_RETURN(const torch::Tensor t, Need(by_name, name));
    if (t.sizes() != torch::IntArrayRef(sizes)) {
      return absl::InvalidArgumentError(
          absl::StrCat("tensor '", name, "' is ", Sizes(t), "; an R2D2Net of hidden size ",
                       shape.hid_dim, " (from fc_a), ", shape.in_dim, " inputs and ", shape.out_dim,
                       " actions has it [", absl::StrJoin(sizes, ", "), "]"));
    }
  }
  std::vector<std::string> unexpected;
  for (const auto& [name, t] : tensors) {
    if (!expected.count(name)) unexpected.push_back(name);
  }
  if (!unexpected.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the file has tensors no R2D2Net has: ", absl::StrJoin(unexpected, ", ")));
  }
  return shape;
}

absl::StatusOr<hanabi_sad::RunConfig> ConfigForReference(const ReferenceShape& shape,
                                                         bool skip_connect) {
  std::vector<std::string> seen;
  for (const char* observation : {"SAD", "BELIEF"}) {
    for (int players = 2; players <= 5; ++players) {
      std::vector<std::string> overrides = {
          "game.preset=Hanabi-Full", absl::StrCat("game.players=", players),
          absl::StrCat("game.observation=", observation),
          // VDN with the greedy-action input is the method SAD; without it, VDN.
          absl::StrCat("learner.method=", std::string(observation) == "SAD" ? "SAD" : "VDN"),
          absl::StrCat("model.hidden_size=", shape.hid_dim),
          absl::StrCat("model.lstm_layers=", shape.num_lstm_layer),
          absl::StrCat("model.fc_layers=", shape.num_fc_layer),
          absl::StrCat("model.skip_connect=", skip_connect ? "true" : "false"),
          absl::StrCat("model.aux_head=", shape.pred_dim > 0 ? "true" : "false")};
      ASSIGN_OR_RETURN(hanabi_sad::RunConfig config, ResolveRunConfig("", overrides));
      ASSIGN_OR_RETURN(GameShape game, ShapeOf(config.game()));
      seen.push_back(absl::StrCat(players, " players ", observation, ": ", game.observation_size,
                                  " x ", game.num_actions));
      if (game.observation_size != shape.in_dim || game.num_actions != shape.out_dim) continue;
      if (shape.pred_dim > 0 && shape.pred_dim != 3 * game.aux_slots) {
        return absl::InvalidArgumentError(absl::StrCat(
            "the file's inputs fit ", players, "-player Hanabi-Full (", observation,
            " observation), whose hands of ", game.aux_slots, " cards need an aux head (pred) of ",
            3 * game.aux_slots, " outputs; the file's has ", shape.pred_dim));
      }
      return config;
    }
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "the file's network takes ", shape.in_dim, " inputs and gives ", shape.out_dim,
      " actions, which fits no game here (inputs x actions: ", absl::StrJoin(seen, "; "), ")"));
}

absl::StatusOr<R2d2Net> NetFromReference(const StateDict& tensors, const R2d2Options& options) {
  ASSIGN_OR_RETURN(R2d2Net net, CreateR2d2Net(options));
  std::map<std::string, torch::Tensor> by_name(tensors.begin(), tensors.end());
  auto params = net->named_parameters();
  torch::NoGradGuard no_grad;
  size_t copied = 0;
  for (const auto& [theirs, ours] :
       NameMap(options.fc_layers, options.lstm_layers, options.aux_slots > 0)) {
    auto it = by_name.find(theirs);
    torch::Tensor* param = params.find(ours);
    if (it == by_name.end() || param == nullptr || param->sizes() != it->second.sizes()) {
      return absl::InvalidArgumentError(
          absl::StrCat("tensor '", theirs, "' does not fit ", options.Describe()));
    }
    param->copy_(it->second);
    ++copied;
  }
  if (copied != params.size() || copied != tensors.size()) {
    return absl::InvalidArgumentError(absl::StrCat("the file's ", tensors.size(),
                                                   " tensors do not fill the ", params.size(),
                                                   " of ", options.Describe()));
  }
  net->eval();
  return net;
}

absl::StatusOr<StateDict> ReferenceFromNet(R2d2Net& net, int64_t pred_dim) {
  const R2d2Options& options = net->options();
  if (options.tabular) {
    return absl::InvalidArgumentError("a tabular agent has no R2D2Net to export");
  }
  auto params = net->named_parameters();
  StateDict out;
  for (const auto& [theirs, ours] : NameMap(options.fc_layers, options.lstm_layers, true)) {
    torch::Tensor* param = params.find(ours);
    torch::Tensor t;
    if (param != nullptr) {
      t = param->detach().to(torch::kCPU).contiguous().clone();
    } else if (theirs == "pred.weight") {
      t = torch::zeros({pred_dim, options.hidden_size});
    } else if (theirs == "pred.bias") {
      t = torch::zeros({pred_dim});
    } else {
      return absl::InternalError(absl::StrCat("the network has no parameter ", ours));
    }
    out.emplace_back(theirs, t);
  }
  return out;
}

std::vector<std::string> ReferenceModules(const R2d2Options& options) {
  std::vector<std::string> modules = {"net"};
  for (int64_t k = 0; k < 2 * options.fc_layers; ++k) modules.push_back(absl::StrCat("net.", k));
  for (const char* m : {"lstm", "fc_v", "fc_a", "pred"}) modules.push_back(m);
  return modules;
}

absl::StatusOr<std::string> ImportReference(const std::string& pthw, const std::string& out,
                                            bool skip_connect) {
  ASSIGN_OR_RETURN(StateDict tensors, ReadStateDict(pthw));
  auto fail = [&](const absl::Status& s) {
    return absl::Status(s.code(), absl::StrCat(pthw, ": ", s.message()));
  };
  absl::StatusOr<ReferenceShape> shape = ShapeOfReference(tensors);
  if (!shape.ok()) return fail(shape.status());
  absl::StatusOr<hanabi_sad::RunConfig> config = ConfigForReference(*shape, skip_connect);
  if (!config.ok()) return fail(config.status());
  ASSIGN_OR_RETURN(R2d2Options options, NetOptionsFor(*config));
  absl::StatusOr<R2d2Net> net = NetFromReference(tensors, options);
  if (!net.ok()) return fail(net.status());
  ASSIGN_OR_RETURN(auto trainer, Trainer::Create(*config));
  RETURN_IF_ERROR(trainer->InitializeFrom(*net));
  // Written beside its place and renamed, so a failed import leaves no partial checkpoint.
  ASSIGN_OR_RETURN(const std::string archive, trainer->Serialize(Trainer::Fingerprint(*config)));
  RETURN_IF_ERROR(WriteCheckpointFile(out, archive));
  return absl::StrCat(pthw, " -> ", out, ": ", GameIdentity(config->game()), "; ",
                      options.Describe(), " (", options.NumParameters(), " parameters)");
}

absl::StatusOr<std::string> ExportReference(const std::string& checkpoint, const std::string& out) {
  ASSIGN_OR_RETURN(CheckpointPolicy policy, ReadCheckpointPolicy(checkpoint));
  if (policy.config.game().kind() != hanabi_sad::GameConfig::HANABI) {
    return absl::InvalidArgumentError(
        absl::StrCat(policy.path, " is an agent of the matrix game; the reference's play Hanabi"));
  }
  ASSIGN_OR_RETURN(GameShape game, ShapeOf(policy.config.game()));
  ASSIGN_OR_RETURN(StateDict tensors, ReferenceFromNet(policy.net, 3 * game.aux_slots));
  const R2d2Options& o = policy.net->options();
  RETURN_IF_ERROR(WriteStateDict(out, tensors, ReferenceModules(o)));
  return absl::StrCat(
      policy.path, " (update ", policy.updates, ") -> ", out,
      "; in the reference: agent = ", "r2d2.R2D2Agent(False, 3, 0.999, 0.9, \"cpu\", ",
      o.observation_size, ", ", o.hidden_size, ", ", o.num_actions, ", ", o.lstm_layers, ", ",
      game.aux_slots, ", False, num_fc_layer=", o.fc_layers,
      ", skip_connect=", o.skip_connect ? "True" : "False",
      "); utils.load_weight(agent.online_net, \"", out, "\", \"cpu\")",
      o.aux_slots > 0 ? "" : " (its pred head is zeros: this agent has no aux head)");
}

}  // namespace hanabi::learner
