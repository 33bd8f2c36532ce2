#include "tests/reference/sad_reference.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"
#include "common/model/game_group.h"
#include "common/model/priority.h"
#include "common/model/r2d2_net.h"
#include "common/model/torch_error.h"
#include "learner/trainer.h"
#include "learner/training_batch.h"
#include "tests/data_files.h"
#include "torch/torch.h"

namespace hanabi {
namespace {

using Json = nlohmann::json;

// A golden tensor, {"shape", "dtype", "data"}, as float32 or int64.
absl::StatusOr<torch::Tensor> TensorOf(const Json& j, const std::string& name) {
  if (!j.is_object() || !j.contains("shape") || !j.contains("data")) {
    return absl::InvalidArgumentError(absl::StrCat("'", name, "' is not a tensor"));
  }
  std::vector<int64_t> shape = j["shape"].get<std::vector<int64_t>>();
  const std::vector<double> data = j["data"].get<std::vector<double>>();
  torch::Tensor t = torch::tensor(data, torch::kFloat64);
  int64_t count = 1;
  for (int64_t d : shape) count *= d;
  if (count != t.numel()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "'", name, "' has ", t.numel(), " values for shape [", absl::StrJoin(shape, ", "), "]"));
  }
  const bool integer = j.value("dtype", "float32") == "int64";
  return t.view(shape).to(integer ? torch::kInt64 : torch::kFloat32);
}

// Coordinates of flat index i in `shape`, for messages.
std::string Coordinates(const std::vector<int64_t>& shape, int64_t i) {
  std::vector<int64_t> at(shape.size());
  for (int d = static_cast<int>(shape.size()) - 1; d >= 0; --d) {
    at[d] = i % shape[d];
    i /= shape[d];
  }
  return absl::StrCat("[", absl::StrJoin(at, ", "), "]");
}

class Checker {
 public:
  explicit Checker(const Json& golden) : golden_(golden) {}

  ReferenceCheckResult& result() { return result_; }

  // `ours` against the reference tensor `expected` (any shape with the same values in C
  // order: the project's [T, B*P] rows are the reference's [T, B, P]).
  absl::Status Compare(const std::string& quantity, const torch::Tensor& ours,
                       const torch::Tensor& expected, double tolerance) {
    const torch::Tensor a = ours.detach().to(torch::kCPU).contiguous().flatten();
    const torch::Tensor b = expected.to(torch::kCPU).contiguous().flatten();
    const std::vector<int64_t> shape(expected.sizes().begin(), expected.sizes().end());
    if (a.numel() != b.numel()) {
      return absl::FailedPreconditionError(absl::StrCat(
          quantity, ": the project computes ", a.numel(), " values, the reference ", b.numel()));
    }
    ++result_.quantities;
    result_.values += a.numel();
    if (b.scalar_type() == torch::kInt64) {
      const torch::Tensor ai = a.to(torch::kInt64);
      for (int64_t i = 0; i < b.numel(); ++i) {
        if (ai[i].item<int64_t>() != b[i].item<int64_t>()) {
          return absl::FailedPreconditionError(
              absl::StrCat(quantity, Coordinates(shape, i), " (flat index ", i, "): ours ",
                           ai[i].item<int64_t>(), ", reference ", b[i].item<int64_t>()));
        }
      }
      return absl::OkStatus();
    }
    const torch::Tensor ad = a.to(torch::kFloat64), bd = b.to(torch::kFloat64);
    const double scale = std::max(1e-3, bd.abs().max().item<double>());
    const double allowed = tolerance * scale;
    const torch::Tensor diff = (ad - bd).abs();
    const int64_t worst = diff.argmax().item<int64_t>();
    const double ratio = diff[worst].item<double>() / allowed;
    if (ratio > result_.worst_ratio) {
      result_.worst_ratio = ratio;
      result_.worst = absl::StrCat(quantity, Coordinates(shape, worst));
    }
    if (ratio > 1 || std::isnan(ratio)) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "%s%s (flat index %d): ours %.9g, reference %.9g; |difference| %.3g > %.3g (%g of the "
          "tensor's scale %.3g)",
          quantity, Coordinates(shape, worst), worst, ad[worst].item<double>(),
          bd[worst].item<double>(), diff[worst].item<double>(), allowed, tolerance, scale));
    }
    return absl::OkStatus();
  }

  absl::Status CompareTo(const std::string& section, const std::string& key,
                         const torch::Tensor& ours, double tolerance) {
    if (!golden_[section].contains(key)) {
      return absl::InvalidArgumentError(absl::StrCat("no '", section, ".", key, "'"));
    }
    const Json& j = golden_[section][key];
    if (j.is_number()) {
      return Compare(key, ours, torch::tensor({j.get<double>()}, torch::kFloat32), tolerance);
    }
    ASSIGN_OR_RETURN(auto expected, TensorOf(j, key));
    return Compare(section == "outputs" ? key : absl::StrCat(section, ".", key), ours, expected,
                   tolerance);
  }

 private:
  const Json& golden_;
  ReferenceCheckResult result_;
};

// The project's parameter names and the reference's (R2D2Net.state_dict()).
std::string ReferenceName(const std::string& ours) {
  static const std::map<std::string, std::string> kPrefixes = {
      {"input.", "net.0."}, {"value.", "fc_v."}, {"advantage.", "fc_a."}, {"aux.", "pred."}};
  for (const auto& [from, to] : kPrefixes) {
    if (ours.rfind(from, 0) == 0) return to + ours.substr(from.size());
  }
  return ours;  // lstm.* are named alike
}

absl::Status LoadWeights(const Json& weights, R2d2Net& net) {
  torch::NoGradGuard no_grad;
  for (auto& item : net->named_parameters()) {
    const std::string name = ReferenceName(item.key());
    if (!weights.contains(name)) {
      return absl::InvalidArgumentError(absl::StrCat("no weights for ", name));
    }
    ASSIGN_OR_RETURN(auto t, TensorOf(weights[name], name));
    if (t.sizes() != item.value().sizes()) {
      return absl::InvalidArgumentError(
          absl::StrCat("weights ", name, " have shape ", c10::str(t.sizes()),
                       "; the project's network ", c10::str(item.value().sizes())));
    }
    item.value().copy_(t);
  }
  return absl::OkStatus();
}

// Legal bit sets of the rows of a [R, A] 0/1 tensor.
std::vector<uint64_t> LegalBits(const torch::Tensor& legal) {
  std::vector<uint64_t> bits(legal.size(0), 0);
  const torch::Tensor l = legal.to(torch::kFloat32).contiguous();
  for (int64_t r = 0; r < l.size(0); ++r) {
    for (int64_t a = 0; a < l.size(1); ++a) {
      if (l[r][a].item<float>() > 0.5f) bits[r] |= uint64_t{1} << a;
    }
  }
  return bits;
}

// The acting greedy action of every row, as the actor picks it (GameGroup).
torch::Tensor ActingGreedy(const torch::Tensor& q, const torch::Tensor& legal) {
  const torch::Tensor rows = q.to(torch::kCPU).contiguous();
  const std::vector<uint64_t> bits = LegalBits(legal);
  std::vector<int64_t> greedy(bits.size());
  for (size_t r = 0; r < bits.size(); ++r) {
    greedy[r] = GreedyLegalAction(
        absl::MakeConstSpan(rows.data_ptr<float>() + r * rows.size(1), rows.size(1)), bits[r]);
  }
  return torch::tensor(greedy, torch::kInt64);
}

struct Case {
  std::string name;
  bool vdn = true;
  int64_t players = 0, T = 0, B = 0;
  R2d2Options net;
  learner::LossOptions loss;
  double grad_clip = 0;
};

absl::StatusOr<Case> CaseOf(const Json& golden) {
  if (!golden.contains("config") || !golden.contains("weights") || !golden.contains("batch") ||
      !golden.contains("outputs")) {
    return absl::InvalidArgumentError("not a sad-golden file (config, weights, batch, outputs)");
  }
  const Json& c = golden["config"];
  Case k;
  try {
    k.name = c.at("case").get<std::string>();
    k.vdn = c.at("vdn").get<bool>();
    k.players = c.at("players").get<int64_t>();
    k.T = c.at("T").get<int64_t>();
    k.B = c.at("B").get<int64_t>();
    k.net.observation_size = c.at("obs_dim").get<int64_t>();
    k.net.num_actions = c.at("num_actions").get<int64_t>();
    k.net.hidden_size = c.at("hidden").get<int64_t>();
    k.net.lstm_layers = c.at("lstm_layers").get<int64_t>();
    k.loss.aux_weight = c.at("pred_weight").get<double>();
    k.net.aux_slots = k.loss.aux_weight > 0 ? c.at("hand_size").get<int64_t>() : 0;
    k.loss.n_step = c.at("multi_step").get<int>();
    k.loss.gamma = c.at("gamma").get<double>();
    k.grad_clip = c.at("grad_clip").get<double>();
    if (c.at("num_fc_layer").get<int>() != 1 || c.at("skip_connect").get<bool>()) {
      return absl::InvalidArgumentError("the project's network has one input layer, no skip");
    }
  } catch (const Json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("config: ", e.what()));
  }
  return k;
}

// The golden batch as the project's TrainingBatch: VDN one entry per episode ([T, B, P]),
// IQL one seat sequence per entry ([T, B*P, 1], entry n = b*P + p, the reference's order).
absl::StatusOr<learner::TrainingBatch> BatchOf(const Json& j, const Case& k) {
  std::map<std::string, torch::Tensor> t;
  for (const char* key :
       {"priv_s", "legal_move", "a", "own_hand", "raw_reward", "seq_len", "weight"}) {
    ASSIGN_OR_RETURN(auto tensor, TensorOf(j[key], key));
    t[key] = tensor;
  }
  const int64_t T = k.T, B = k.B, P = k.players;
  const int64_t entries = k.vdn ? B : B * P, seats = k.vdn ? P : 1;
  learner::TrainingBatch batch;
  batch.obs = t["priv_s"].reshape({T, entries, seats, -1});
  batch.legal = t["legal_move"].reshape({T, entries, seats, -1});
  batch.actions = t["a"].reshape({T, entries, seats});
  batch.rewards = k.vdn ? t["raw_reward"]
                        : t["raw_reward"].unsqueeze(2).expand({T, B, P}).reshape({T, entries});
  batch.lengths = t["seq_len"].reshape({entries}).to(torch::kInt64);
  batch.weights = t["weight"].reshape({entries});
  // EncodeOwnHandTrinary one-hots to the project's slot classes, 3 for an empty slot.
  const torch::Tensor hand = t["own_hand"].reshape({T, entries, seats, -1, 3});
  batch.aux_targets =
      torch::where(hand.sum(-1) > 0.5, hand.argmax(-1), torch::full({}, 3, torch::kInt64));
  return batch;
}

absl::Status CheckLearnerStep(const Json& golden, const Case& k, R2d2Net& online, R2d2Net& target,
                              Checker& check, const ReferenceTolerance& tol) {
  ASSIGN_OR_RETURN(auto batch, BatchOf(golden["batch"], k));
  ASSIGN_OR_RETURN(auto step,
                   learner::ComputeGradients(online, target, batch, k.loss, torch::kCPU));
  const learner::LossResult& r = step.loss;
  const double v = tol.value;
  for (const auto& [key, ours] : std::vector<std::pair<std::string, torch::Tensor>>{
           {"adv_online", step.online.advantage},
           {"v_online", step.online.value},
           {"q_online", step.online.q},
           {"q_target", step.target.q},
           {"qa_online", r.q_taken},
           {"greedy_a_online", r.greedy},
           {"qa_target", r.q_target_greedy},
           {"td_target", r.td_target},
           {"td_err", r.td_errors},
           {"priority_step", r.td_errors.abs()},
           {"rl_loss_step", r.step_loss},
           {"rl_loss", r.rl_loss},
           {"loss_per_seq", r.loss_per_sequence},
           {"loss", r.loss},
           {"priority", torch::tensor(r.priorities)}}) {
    RETURN_IF_ERROR(check.CompareTo("outputs", key, ours, v));
  }
  // The n-step reward and bootstrap the project derives from the raw rewards and lengths.
  RETURN_IF_ERROR(check.CompareTo("batch", "reward", r.n_step_reward, v));
  RETURN_IF_ERROR(check.CompareTo("batch", "bootstrap", r.bootstrap, v));
  if (k.loss.aux_weight > 0) {
    if (auto s = check.CompareTo("outputs", "aux_logits", step.online.aux_logits, v); !s.ok()) {
      return s;
    }
    RETURN_IF_ERROR(check.CompareTo("outputs", "aux_xent_step", r.aux_step, v));
    RETURN_IF_ERROR(check.CompareTo("outputs", "aux_loss", r.aux_per_sequence, v));
  }
  // Gradients before clipping, the norm clipping reports, and the gradients it leaves.
  const Json& grads = golden["outputs"]["grads"];
  std::vector<torch::Tensor> expected;
  for (auto& item : online->named_parameters()) {
    const std::string name = ReferenceName(item.key());
    ASSIGN_OR_RETURN(auto grad, TensorOf(grads[name], name));
    expected.push_back(grad);
    if (auto s = check.Compare("grads." + name, item.value().grad(), grad, tol.gradient); !s.ok()) {
      return s;
    }
  }
  const double norm = learner::ClipGradients(online, k.grad_clip);
  if (auto s = check.CompareTo("outputs", "grad_norm", torch::tensor({norm}), v); !s.ok()) {
    return s;
  }
  const double coef = golden["outputs"]["clip_coef"].get<double>();
  size_t i = 0;
  for (auto& item : online->named_parameters()) {
    if (auto s = check.Compare("clipped grads." + ReferenceName(item.key()), item.value().grad(),
                               expected[i++] * coef, tol.gradient);
        !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
}

absl::Status CheckActing(const Json& j, R2d2Net& online, Checker& check, double tol) {
  std::map<std::string, torch::Tensor> t;
  for (const char* key : {"priv_s", "legal_move", "h0", "c0"}) {
    ASSIGN_OR_RETURN(auto tensor, TensorOf(j[key], key));
    t[key] = tensor;
  }
  torch::NoGradGuard no_grad;
  const R2d2Output out =
      online->Forward(t["priv_s"].unsqueeze(0), {t["h0"], t["c0"]}, t["legal_move"].unsqueeze(0));
  const torch::Tensor greedy = ActingGreedy(out.q.squeeze(0), t["legal_move"]);
  for (const auto& [key, ours] :
       std::vector<std::pair<std::string, torch::Tensor>>{{"adv", out.advantage.squeeze(0)},
                                                          {"greedy_a", greedy},
                                                          {"a", greedy},  // epsilon 0
                                                          {"new_h0", out.hidden.h},
                                                          {"new_c0", out.hidden.c}}) {
    RETURN_IF_ERROR(check.CompareTo("acting", key, ours, tol));
  }
  return absl::OkStatus();
}

absl::Status CheckTransitionPriority(const Json& j, const Case& k, R2d2Net& online, R2d2Net& target,
                                     Checker& check, double tol) {
  std::map<std::string, torch::Tensor> t;
  for (const char* key : {"priv_s", "legal_move", "a", "next_priv_s", "next_legal_move", "h0", "c0",
                          "next_h0", "next_c0", "reward", "bootstrap"}) {
    ASSIGN_OR_RETURN(auto tensor, TensorOf(j[key], key));
    t[key] = tensor;
  }
  torch::NoGradGuard no_grad;
  const torch::Tensor q =
      online->Forward(t["priv_s"].unsqueeze(0), {t["h0"], t["c0"]}, t["legal_move"].unsqueeze(0))
          .q.squeeze(0);
  const R2d2Hidden next_hidden{t["next_h0"], t["next_c0"]};
  const torch::Tensor next_obs = t["next_priv_s"].unsqueeze(0);
  const torch::Tensor next_legal = t["next_legal_move"].unsqueeze(0);
  const torch::Tensor next_online = online->Forward(next_obs, next_hidden, next_legal).q.squeeze(0);
  const torch::Tensor next_target = target->Forward(next_obs, next_hidden, next_legal).q.squeeze(0);
  // The actor's values: Q of the executed action and the bootstrap network's Q at the online
  // greedy action; summed over a game's seats for VDN, per row for IQL.
  const torch::Tensor greedy = ActingGreedy(next_online, t["next_legal_move"]);
  const torch::Tensor q_taken = q.gather(1, t["a"].unsqueeze(1)).squeeze(1);
  const torch::Tensor next_value = next_target.gather(1, greedy.unsqueeze(1)).squeeze(1);
  const int64_t groups = t["reward"].numel();
  const int64_t per_group = q_taken.numel() / groups;
  const torch::Tensor q_sum = q_taken.view({groups, per_group}).sum(1).contiguous();
  const torch::Tensor next_sum = next_value.view({groups, per_group}).sum(1).contiguous();
  const float gamma_pow_n = GammaPowN(k.loss.gamma, k.loss.n_step);
  std::vector<float> priorities(groups);
  for (int64_t g = 0; g < groups; ++g) {
    priorities[g] =
        TransitionPriority(t["reward"][g].item<float>(), t["bootstrap"][g].item<float>() > 0.5f,
                           gamma_pow_n, next_sum[g].item<float>(), q_sum[g].item<float>());
  }
  return check.CompareTo("compute_priority", "priority", torch::tensor(priorities), tol);
}

}  // namespace

absl::StatusOr<ReferenceCheckResult> CheckReferenceCase(const Json& golden,
                                                        const ReferenceTolerance& tolerance) {
  ASSIGN_OR_RETURN(auto k, CaseOf(golden));
  Checker check(golden);
  check.result().name = k.name;
  try {
    auto online = CreateR2d2Net(k.net);
    auto target = CreateR2d2Net(k.net);
    if (!online.ok()) return online.status();
    if (!target.ok()) return target.status();
    RETURN_IF_ERROR(LoadWeights(golden["weights"]["online_net"], *online));
    RETURN_IF_ERROR(LoadWeights(golden["weights"]["target_net"], *target));
    for (auto& p : (*target)->parameters()) p.set_requires_grad(false);
    if (auto s = CheckLearnerStep(golden, k, *online, *target, check, tolerance); !s.ok()) {
      return s;
    }
    if (auto s = CheckActing(golden["acting"], *online, check, tolerance.value); !s.ok()) {
      return s;
    }
    if (auto s = CheckTransitionPriority(golden["compute_priority"], k, *online, *target, check,
                                         tolerance.value);
        !s.ok()) {
      return s;
    }
  } catch (const std::exception& e) {
    return absl::InternalError(TorchErrorMessage(e));
  } catch (const Json::exception& e) {
    return absl::InvalidArgumentError(e.what());
  }
  return check.result();
}

absl::StatusOr<ReferenceCheckResult> CheckReferenceFile(const std::string& path,
                                                        const ReferenceTolerance& tolerance) {
  ASSIGN_OR_RETURN(auto text, ReadDataFile(path));
  Json golden = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (golden.is_discarded()) return absl::InvalidArgumentError(absl::StrCat(path, ": not JSON"));
  auto result = CheckReferenceCase(golden, tolerance);
  if (!result.ok()) {
    return absl::Status(result.status().code(),
                        absl::StrCat(path, ": ", result.status().message()));
  }
  return result;
}

absl::StatusOr<std::vector<std::string>> ListReferenceFiles(const std::string& path) {
  return ListDataFiles(path, {".json", ".json.gz"}, "golden reference");
}

}  // namespace hanabi
