#include "common/model/model_weights.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <tuple>

#include "common/hanabi/hanabi_env.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

R2d2Options Options(int64_t obs = 20, int64_t hidden = 16) {
  R2d2Options o;
  o.observation_size = obs;
  o.num_actions = 5;
  o.hidden_size = hidden;
  return o;
}

TEST(ModelWeightsTest, ChunkedRoundTripGivesIdenticalOutputs) {
  torch::manual_seed(1);
  R2d2Net a = *CreateR2d2Net(Options());
  torch::manual_seed(2);
  R2d2Net b = *CreateR2d2Net(Options());
  const torch::Tensor obs = torch::randn({3, 2, 20});
  const torch::Tensor legal = torch::ones({3, 2, Options().num_actions});
  EXPECT_FALSE(torch::allclose(a->Forward(obs, a->InitialHidden(2), legal).q,
                               b->Forward(obs, b->InitialHidden(2), legal).q));
  auto chunks = ChunkWeights(7, 70, ExportWeights(a), /*max_chunk_bytes=*/2048);
  EXPECT_GT(chunks.size(), 2u);
  for (size_t i = 1; i < chunks.size(); ++i) {
    int64_t bytes = 0;
    for (const auto& t : chunks[i].tensors()) bytes += t.tensor().data().size();
    EXPECT_TRUE(bytes <= 2048 || chunks[i].tensors_size() == 1);
  }
  auto weights = AssembleWeights(chunks);
  ASSERT_TRUE(weights.ok()) << weights.status();
  EXPECT_EQ(weights->version, 7);
  EXPECT_EQ(weights->updates, 70);
  ASSERT_TRUE(ImportWeights(weights->tensors, b).ok());
  EXPECT_TRUE(torch::equal(a->Forward(obs, a->InitialHidden(2), legal).q,
                           b->Forward(obs, b->InitialHidden(2), legal).q));
}

TEST(ModelWeightsTest, WeightsOfAnotherArchitectureOrGameAreRefused) {
  R2d2Net paper = *CreateR2d2Net(Options(20, 16));
  R2d2Net other_game = *CreateR2d2Net(Options(30, 16));
  const auto weights = ExportWeights(paper);
  const absl::Status s = ImportWeights(weights, other_game);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("'input.weight' is [16, 20] in the weights but [16, 30]"));
  R2d2Options aux = Options();
  aux.aux_slots = 2;
  R2d2Net with_aux = *CreateR2d2Net(aux);
  EXPECT_THAT(ImportWeights(weights, with_aux).message(), HasSubstr("tensors, this network has"));

  auto chunks = ChunkWeights(1, 10, weights, 1 << 20);
  chunks[0].set_num_tensors(chunks[0].num_tensors() + 1);
  EXPECT_THAT(AssembleWeights(chunks).status().message(), HasSubstr("arrived"));
}

TEST(ModelWeightsTest, NonFiniteWeightsAreRefusedInEveryEncodingAndNothingChanges) {
  torch::manual_seed(1);
  R2d2Net net = *CreateR2d2Net(Options());
  torch::manual_seed(2);
  R2d2Net diverged = *CreateR2d2Net(Options());
  {
    torch::NoGradGuard no_grad;
    diverged->parameters()[2].view(-1)[3] = std::numeric_limits<float>::infinity();
    diverged->parameters()[4].view(-1)[0] = std::nanf("");
  }
  const std::vector<torch::Tensor> before = net->parameters();
  std::vector<torch::Tensor> copies;
  for (const auto& p : before) copies.push_back(p.detach().clone());
  for (auto encoding :
       {hanabi_sad::DTYPE_FLOAT32, hanabi_sad::DTYPE_BFLOAT16, hanabi_sad::DTYPE_FLOAT16}) {
    auto encoded = EncodeWeights(ExportWeights(diverged), encoding);
    ASSERT_TRUE(encoded.ok());
    EXPECT_EQ(CheckWeightsFinite(*encoded).code(), absl::StatusCode::kFailedPrecondition);
    const absl::Status s = ImportWeights(*encoded, net);
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << encoding;
    EXPECT_THAT(s.message(), HasSubstr("not finite"));
  }
  for (size_t i = 0; i < copies.size(); ++i) EXPECT_TRUE(torch::equal(before[i], copies[i])) << i;
  // The largest finite values of each encoding are weights like any other.
  R2d2Net large = *CreateR2d2Net(Options());
  {
    torch::NoGradGuard no_grad;
    large->parameters()[0].view(-1)[0] = 65504.0f;  // float16's largest
  }
  for (auto encoding :
       {hanabi_sad::DTYPE_FLOAT32, hanabi_sad::DTYPE_BFLOAT16, hanabi_sad::DTYPE_FLOAT16}) {
    EXPECT_TRUE(CheckWeightsFinite(*EncodeWeights(ExportWeights(large), encoding)).ok())
        << encoding;
  }
}

// Found by tests/fuzz/weights_fuzzer (regressions/weights/): one tensor sent twice in place of
// another passed the count check and left the other parameter as it was.
TEST(ModelWeightsTest, ATensorSentTwiceIsRefusedAndNothingChanges) {
  torch::manual_seed(1);
  R2d2Net net = *CreateR2d2Net(Options());
  const auto before = ExportWeights(net);
  auto weights = before;
  weights[1] = weights[0];
  std::vector<float> ones(weights[0].tensor().data().size() / 4, 1.0f);
  weights[0].mutable_tensor()->set_data(ones.data(), ones.size() * 4);
  const absl::Status s = ImportWeights(weights, net);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr("'" + before[0].name() + "' twice"));
  const auto after = ExportWeights(net);
  for (size_t i = 0; i < before.size(); ++i) {
    EXPECT_EQ(after[i].tensor().data(), before[i].tensor().data()) << before[i].name();
  }
}

// Observations and legal masks of 2-player Hanabi-Full under random play, as the actor's
// network sees them: [1, N, 838] and [1, N, 21].
std::pair<torch::Tensor, torch::Tensor> RecordedObservations(int games) {
  HanabiEnvOptions options;
  options.params.players = 2;
  options.params.seed = 5;
  auto env = *HanabiEnv::Create(options);
  std::mt19937_64 rng(6);
  std::vector<float> obs, legal;
  for (int g = 0; g < games; ++g) {
    env->Reset();
    while (!env->Terminal()) {
      const int p = env->CurrentPlayer();
      std::vector<float> o(env->ObservationSize());
      env->WriteObservation(p, absl::MakeSpan(o));
      obs.insert(obs.end(), o.begin(), o.end());
      const uint64_t mask = env->LegalActions(p);
      std::vector<int> moves;
      for (int a = 0; a < env->NumActions(); ++a) {
        legal.push_back((mask >> a) & 1 ? 1.0f : 0.0f);
        if ((mask >> a) & 1) moves.push_back(a);
      }
      const int move = moves[rng() % moves.size()];
      EXPECT_TRUE(env->Step(move, move).ok());
    }
  }
  const int64_t n = static_cast<int64_t>(legal.size()) / env->NumActions();
  return {torch::tensor(obs).view({1, n, env->ObservationSize()}),
          torch::tensor(legal).view({1, n, env->NumActions()})};
}

TEST(ModelWeightsTest, HalfPrecisionEncodingsRoundTripWithinTheirRounding) {
  // The paper's 2-player SAD network.
  R2d2Options o;
  o.observation_size = 838;
  o.num_actions = 21;
  torch::manual_seed(3);
  R2d2Net learner = *CreateR2d2Net(o);
  R2d2Net actor = *CreateR2d2Net(o);
  const auto weights = ExportWeights(learner);
  const auto [obs, legal] = RecordedObservations(16);
  torch::NoGradGuard no_grad;
  const int64_t n = obs.size(1);
  const torch::Tensor q = learner->Forward(obs, learner->InitialHidden(n), legal).q;
  const torch::Tensor legal_q = q.masked_select(legal > 0);
  int64_t float_bytes = 0;
  for (const auto& w : weights) float_bytes += static_cast<int64_t>(w.tensor().data().size());

  for (const auto& [encoding, dtype, bound] :
       {std::make_tuple(hanabi_sad::DTYPE_BFLOAT16, torch::kBFloat16, 0.02),
        std::make_tuple(hanabi_sad::DTYPE_FLOAT16, torch::kFloat16, 0.002)}) {
    auto encoded = EncodeWeights(weights, encoding);
    ASSERT_TRUE(encoded.ok()) << encoded.status();
    int64_t bytes = 0;
    for (const auto& w : *encoded) {
      EXPECT_EQ(w.tensor().dtype(), encoding);
      bytes += static_cast<int64_t>(w.tensor().data().size());
    }
    EXPECT_EQ(2 * bytes, float_bytes);
    ASSERT_TRUE(ImportWeights(*encoded, actor).ok());
    // Every parameter is the learner's rounded to the encoding, nothing else.
    auto mine = actor->named_parameters();
    for (const auto& p : learner->named_parameters()) {
      EXPECT_TRUE(torch::equal(*mine.find(p.key()), p.value().to(dtype).to(torch::kFloat32)))
          << p.key();
    }
    const torch::Tensor actor_q =
        actor->Forward(obs, actor->InitialHidden(n), legal).q.masked_select(legal > 0);
    const double diff = (actor_q - legal_q).abs().max().item<double>();
    const double scale = legal_q.abs().max().item<double>();
    std::printf(
        "%s: max |Q difference| %.3g over %lld legal actions of %lld observations "
        "(max |Q| %.3g)\n",
        hanabi_sad::DType_Name(encoding).c_str(), diff, static_cast<long long>(legal_q.numel()),
        static_cast<long long>(n), scale);
    EXPECT_GT(diff, 0) << "the encoding must round something";
    EXPECT_LT(diff, bound * std::max(scale, 1.0)) << hanabi_sad::DType_Name(encoding);
  }

  // Float32 is the tensors themselves; other dtypes are refused.
  auto same = EncodeWeights(weights, hanabi_sad::DTYPE_FLOAT32);
  ASSERT_TRUE(same.ok());
  ASSERT_TRUE(ImportWeights(*same, actor).ok());
  EXPECT_TRUE(torch::equal(actor->Forward(obs, actor->InitialHidden(n), legal).q, q));
  EXPECT_EQ(EncodeWeights(weights, hanabi_sad::DTYPE_INT32).status().code(),
            absl::StatusCode::kInvalidArgument);
  // A half-precision tensor with a float32 tensor's byte count is refused, naming it.
  auto bad = *EncodeWeights(weights, hanabi_sad::DTYPE_FLOAT16);
  bad[0].mutable_tensor()->mutable_data()->append("xx");
  const absl::Status s = ImportWeights(bad, actor);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), HasSubstr(bad[0].name()));
}

}  // namespace
}  // namespace hanabi
