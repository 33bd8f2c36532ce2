// The reference SAD code's agents (shared/reference/sad_agents, its README): imported, exported
// back bit for bit, the same network outputs on recorded positions, and every evaluation game
// played exactly as the reference played it.
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/model/evaluation.h"
#include "common/model/state_dict_file.h"
#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "learner/checkpoints.h"
#include "learner/learner.h"
#include "learner/reference_agents.h"
#include "learner/trainer.h"
#include "nlohmann/json.hpp"
#include "tests/data_files.h"

namespace hanabi::learner {
namespace {

using ::testing::HasSubstr;
using Json = nlohmann::json;

const std::string kDir = HANABI_SAD_AGENTS_DIR;

Json Load(const std::string& name) {
  auto text = ReadDataFile(kDir + "/" + name);
  EXPECT_TRUE(text.ok()) << text.status();
  return Json::parse(text.ok() ? *text : "{}");
}

// {"shape": [...], "data": [...]} as a float tensor.
torch::Tensor TensorOf(const Json& j) {
  std::vector<int64_t> shape = j["shape"].get<std::vector<int64_t>>();
  std::vector<float> data;
  for (const Json& v : j["data"]) data.push_back(static_cast<float>(v.get<double>()));
  return torch::tensor(data).view(shape);
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          absl::StrCat("sad_agents_test_", getpid(), "_", name))
      .string();
}

class SadAgentsTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    manifest_ = Load(GetParam() + ".json");
    pthw_ = kDir + "/" + GetParam() + ".pthw";
    checkpoint_ = TempPath(GetParam() + ".pt");
    auto imported = ImportReference(pthw_, checkpoint_, manifest_["shape"]["skip_connect"]);
    ASSERT_TRUE(imported.ok()) << imported.status();
    auto policy = ReadCheckpointPolicy(checkpoint_);
    ASSERT_TRUE(policy.ok()) << policy.status();
    policy_ = *std::move(policy);
  }
  void TearDown() override { std::filesystem::remove(checkpoint_); }

  Json manifest_;
  std::string pthw_, checkpoint_;
  CheckpointPolicy policy_;
};

TEST_P(SadAgentsTest, ReadsTheShapeTheManifestGives) {
  auto tensors = ReadStateDict(pthw_);
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  const Json& listed = manifest_["state_dict"];
  ASSERT_EQ(tensors->size(), listed.size());
  for (size_t i = 0; i < listed.size(); ++i) {
    EXPECT_EQ((*tensors)[i].first, listed[i]["name"].get<std::string>());
    EXPECT_EQ((*tensors)[i].second.sizes().vec(), listed[i]["shape"].get<std::vector<int64_t>>());
  }
  auto shape = ShapeOfReference(*tensors);
  ASSERT_TRUE(shape.ok()) << shape.status();
  const Json& s = manifest_["shape"];
  EXPECT_EQ(shape->in_dim, s["in_dim"].get<int64_t>());
  EXPECT_EQ(shape->hid_dim, s["hid_dim"].get<int64_t>());
  EXPECT_EQ(shape->out_dim, s["out_dim"].get<int64_t>());
  EXPECT_EQ(shape->num_lstm_layer, s["num_lstm_layer"].get<int64_t>());
  EXPECT_EQ(shape->num_fc_layer, s["num_fc_layer"].get<int64_t>());
  EXPECT_EQ(shape->pred_dim, 3 * s["hand_size"].get<int64_t>());
  EXPECT_EQ(policy_.net->options().NumParameters(), manifest_["num_parameters"].get<int64_t>());
  EXPECT_EQ(policy_.config.game().players(), s["num_player"].get<int>());
}

TEST_P(SadAgentsTest, ExportsBackTheSameTensorsBitForBit) {
  const std::string exported = TempPath(GetParam() + ".pthw");
  auto result = ExportReference(checkpoint_, exported);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_THAT(*result, HasSubstr("utils.load_weight"));
  auto original = ReadStateDict(pthw_);
  auto back = ReadStateDict(exported);
  std::filesystem::remove(exported);
  ASSERT_TRUE(original.ok() && back.ok()) << back.status();
  ASSERT_EQ(back->size(), original->size());
  for (size_t i = 0; i < original->size(); ++i) {
    EXPECT_EQ((*back)[i].first, (*original)[i].first);
    EXPECT_TRUE(torch::equal((*back)[i].second, (*original)[i].second)) << (*original)[i].first;
  }
}

// The trace's first moves of games 0 and 1: our observations and legal moves are its priv_s
// and legal_move, and the network gives its adv (acting), q (the training pass), greedy action
// and final LSTM state.
TEST_P(SadAgentsTest, MatchesTheRecordedNetworkOutputs) {
  const Json trace = Load(GetParam() + ".trace.json.gz");
  R2d2Net net = policy_.net;
  torch::NoGradGuard no_grad;
  double max_adv = 0, max_q = 0, max_state = 0, max_obs = 0;
  for (const Json& e : trace["steps"]["episodes"]) {
    const torch::Tensor priv_s = TensorOf(e["priv_s"]), legal = TensorOf(e["legal_move"]);
    const torch::Tensor adv = TensorOf(e["adv"]), q = TensorOf(e["q"]);
    const auto greedy = e["greedy_a"]["data"].get<std::vector<int64_t>>();
    const auto acts = e["a"]["data"].get<std::vector<int64_t>>();
    const int T = e["T"], players = priv_s.size(1);
    auto env = CreateEnvironment(policy_.config.game(), e["seed"].get<uint32_t>(), players);
    ASSERT_TRUE(env.ok()) << env.status();
    (*env)->Reset();
    std::vector<R2d2Hidden> hidden(players, net->InitialHidden(1));
    for (int t = 0; t < T; ++t) {
      for (int p = 0; p < players; ++p) {
        std::vector<float> obs((*env)->ObservationSize()), mask((*env)->NumActions());
        (*env)->WriteObservation(p, absl::MakeSpan(obs));
        (*env)->WriteLegalMask(p, absl::MakeSpan(mask));
        max_obs = std::max(max_obs, (torch::tensor(obs) - priv_s[t][p]).abs().max().item<double>());
        ASSERT_TRUE(torch::equal(torch::tensor(mask), legal[t][p]))
            << "move " << t << " seat " << p;
        const torch::Tensor x = priv_s[t][p].view({1, 1, -1}), l = legal[t][p].view({1, 1, -1});
        R2d2Output acting = net->Forward(x, hidden[p], l, Pass::kActing);
        R2d2Output training = net->Forward(x, hidden[p], l, Pass::kTraining);
        max_adv =
            std::max(max_adv, (acting.advantage.view(-1) - adv[t][p]).abs().max().item<double>());
        max_q = std::max(max_q, (training.q.view(-1) - q[t][p]).abs().max().item<double>());
        EXPECT_EQ(GreedyActions(acting.advantage, l).item<int64_t>(), greedy[t * players + p])
            << "game " << e["game"] << " move " << t << " seat " << p;
        hidden[p] = acting.hidden;
      }
      const int mover = e["current_player"][t];
      ASSERT_TRUE((*env)->Step(acts[t * players + mover], greedy[t * players + mover]).ok());
    }
    const torch::Tensor h = TensorOf(e["h_final"]), c = TensorOf(e["c_final"]);
    for (int p = 0; p < players; ++p) {
      max_state = std::max(max_state, (hidden[p].h.squeeze(1) - h[p]).abs().max().item<double>());
      max_state = std::max(max_state, (hidden[p].c.squeeze(1) - c[p]).abs().max().item<double>());
    }
  }
  // float32 rounding: values of order 1, the reference's own float64 recomputation agreed to
  // 1e-6 relative, and the worst difference measured here is 1.8e-7.
  EXPECT_LT(max_obs, 1e-6);
  EXPECT_LT(max_adv, 1e-6);
  EXPECT_LT(max_q, 1e-6);
  EXPECT_LT(max_state, 1e-6);
  std::printf("%s: max |difference| observations %.2g, adv %.2g, q %.2g, LSTM state %.2g\n",
              GetParam().c_str(), max_obs, max_adv, max_q, max_state);
}

// Every evaluation game on the reference's seeds: the same moves and score, except where the
// golden README lists a near-tie decision.
TEST_P(SadAgentsTest, PlaysEveryEvaluationGameAsTheReference) {
  const Json trace = Load(GetParam() + ".trace.json.gz");
  const Json& evaluation = manifest_["evaluation"];
  std::set<int64_t> near_ties;
  for (const Json& c : evaluation["sequential_replay"]["close_decisions"])
    near_ties.insert(c["game"].get<int64_t>());
  EvaluationOptions options;
  options.num_games = evaluation["num_game"];
  options.seed = evaluation["eval_seed"];
  std::vector<GameRecord> games;
  options.games = &games;
  auto result = EvaluateGreedy(policy_.config.game(), {policy_.net}, options);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(games.size(), static_cast<size_t>(options.num_games));
  std::sort(games.begin(), games.end(),
            [](const GameRecord& a, const GameRecord& b) { return a.game < b.game; });
  int differing = 0;
  for (const GameRecord& g : games) {
    const Json& golden = trace["games"][g.game];
    ASSERT_EQ(g.seed, golden["seed"].get<uint32_t>());
    const auto moves = golden["actions"].get<std::vector<int>>();
    if (g.moves == moves && g.score == golden["score"].get<int>()) continue;
    size_t first = 0;
    while (first < moves.size() && first < g.moves.size() && moves[first] == g.moves[first])
      ++first;
    const std::string where = absl::StrCat(
        "game ", g.game, " (seed ", g.seed, "): first differing move ", first, ": the reference ",
        first < moves.size() ? absl::StrCat(moves[first]) : "ended", ", here ",
        first < g.moves.size() ? absl::StrCat(g.moves[first]) : "ended", "; scores ",
        golden["score"].get<int>(), " and ", g.score);
    if (near_ties.count(g.game)) {
      std::printf("%s: %s (a listed near-tie)\n", GetParam().c_str(), where.c_str());
      continue;
    }
    ADD_FAILURE() << where;
    ++differing;
  }
  EXPECT_EQ(differing, 0);
  EXPECT_NEAR(result->mean_score, evaluation["mean"].get<double>(), 1e-9);
}

// learner.init_from: a new run starts from the imported agent, and a run of another network
// refuses it, naming both.
TEST_P(SadAgentsTest, StartsALearnerFromTheImportedAgent) {
  hanabi_sad::RunConfig config = policy_.config;
  config.mutable_learner()->set_listen_address("127.0.0.1:0");
  config.mutable_learner()->set_http_address("");
  config.mutable_learner()->set_eval_interval(0);
  config.mutable_learner()->set_init_from(checkpoint_);
  auto learner = Learner::Create(config);
  ASSERT_TRUE(learner.ok()) << learner.status();
  auto ours = (*learner)->trainer().online()->named_parameters();
  for (const auto& p : policy_.net->named_parameters()) {
    EXPECT_TRUE(torch::equal(p.value(), *ours.find(p.key()))) << p.key();
  }
  config.mutable_model()->set_hidden_size(64);
  auto other = Learner::Create(config);
  EXPECT_EQ(other.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(other.status().message(), HasSubstr("learner.init_from"));
  EXPECT_THAT(other.status().message(), HasSubstr("this run's is r2d2 838 -> 64"));
}

INSTANTIATE_TEST_SUITE_P(Golden, SadAgentsTest,
                         ::testing::Values("paper_2p_init", "op_fc2_skip_init", "trained_128x1"));

// A checkpoint trained here (no aux head) exports with the reference's keys, a pred head of
// zeros, and imports back to the same network.
TEST(ExportTest, OurCheckpointExportsInTheReferenceLayoutAndImportsBack) {
  auto config = ResolveRunConfig("", {"model.hidden_size=16", "model.lstm_layers=1"});
  ASSERT_TRUE(config.ok()) << config.status();
  auto trainer = Trainer::Create(*config);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  const std::string dir = TempPath("ours");
  ASSERT_TRUE(WriteCheckpoint(dir, 1, Trainer::Fingerprint(*config), trainer->get()).ok());
  const std::string pthw = TempPath("ours.pthw"), back = TempPath("ours_back.pt");
  auto exported = ExportReference(dir, pthw);
  ASSERT_TRUE(exported.ok()) << exported.status();
  EXPECT_THAT(*exported, HasSubstr("r2d2.R2D2Agent(False, 3, 0.999, 0.9, \"cpu\", 838, 16, 21, 1, 5"));
  EXPECT_THAT(*exported, HasSubstr("pred head is zeros"));
  auto tensors = ReadStateDict(pthw);
  ASSERT_TRUE(tensors.ok()) << tensors.status();
  std::vector<std::string> names;
  for (const auto& t : *tensors) names.push_back(t.first);
  EXPECT_THAT(names, ::testing::ElementsAre("net.0.weight", "net.0.bias", "lstm.weight_ih_l0",
                                            "lstm.weight_hh_l0", "lstm.bias_ih_l0",
                                            "lstm.bias_hh_l0", "fc_v.weight", "fc_v.bias",
                                            "fc_a.weight", "fc_a.bias", "pred.weight", "pred.bias"));
  EXPECT_EQ(tensors->back().second.abs().sum().item<float>(), 0.0f);
  ASSERT_TRUE(ImportReference(pthw, back, false).ok());
  auto reread = ReadCheckpointPolicy(back);
  ASSERT_TRUE(reread.ok()) << reread.status();
  auto theirs = reread->net->named_parameters();
  for (const auto& p : (*trainer)->online()->named_parameters()) {
    EXPECT_TRUE(torch::equal(p.value(), *theirs.find(p.key()))) << p.key();
  }
  std::filesystem::remove_all(dir);
  std::filesystem::remove(pthw);
  std::filesystem::remove(back);
}

// Files that are no agent: a clear error naming what is wrong, and no checkpoint written.
class RefusalTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto tensors = ReadStateDict(kDir + "/trained_128x1.pthw");
    ASSERT_TRUE(tensors.ok()) << tensors.status();
    tensors_ = *std::move(tensors);
  }
  absl::Status Import(const StateDict& tensors) {
    const std::string in = TempPath("bad.pthw"), out = TempPath("bad.pt");
    EXPECT_TRUE(WriteStateDict(in, tensors, {}).ok());
    absl::Status s = ImportReference(in, out, false).status();
    EXPECT_FALSE(std::filesystem::exists(out));
    std::filesystem::remove(in);
    return s;
  }
  StateDict tensors_;
};

TEST_F(RefusalTest, AMissingTensorIsNamed) {
  StateDict fewer;
  for (const auto& t : tensors_) {
    if (t.first != "fc_v.bias") fewer.push_back(t);
  }
  absl::Status s = Import(fewer);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("fc_v.bias"));
}

TEST_F(RefusalTest, AnInputSizeOfNoGameNamesTheSizes) {
  StateDict other = tensors_;
  other[0].second = torch::zeros({128, 100});
  absl::Status s = Import(other);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("100 inputs"));
  EXPECT_THAT(s.message(), HasSubstr("2 players SAD: 838 x 21"));
}

TEST_F(RefusalTest, ATensorOfTheWrongSizeIsNamed) {
  StateDict other = tensors_;
  for (auto& t : other) {
    if (t.first == "lstm.weight_hh_l0") t.second = torch::zeros({512, 64});
  }
  absl::Status s = Import(other);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("lstm.weight_hh_l0"));
}

TEST_F(RefusalTest, AnUnknownTensorIsNamed) {
  StateDict more = tensors_;
  more.emplace_back("publ_net.0.weight", torch::zeros({2, 2}));
  absl::Status s = Import(more);
  EXPECT_THAT(s.message(), HasSubstr("publ_net.0.weight"));
}

TEST(StateDictFileTest, RefusesWhatIsNoStateDict) {
  const std::string path = TempPath("not_a_zip.pthw");
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    std::fputs("certainly not a zip archive", f);
    std::fclose(f);
  }
  auto read = ReadStateDict(path);
  std::filesystem::remove(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(read.status().message(), HasSubstr("not a zip-format torch.save file"));
  EXPECT_EQ(ReadStateDict(TempPath("absent.pthw")).status().code(), absl::StatusCode::kNotFound);
}

TEST(StateDictFileTest, RefusesATruncatedFile) {
  auto bytes = ReadDataFile(kDir + "/trained_128x1.pthw");
  ASSERT_TRUE(bytes.ok());
  const std::string path = TempPath("truncated.pthw");
  {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    std::fwrite(bytes->data(), 1, bytes->size() / 2, f);
    std::fclose(f);
  }
  auto read = ReadStateDict(path);
  std::filesystem::remove(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace hanabi::learner
