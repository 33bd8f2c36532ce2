#include "common/model/model_weights.h"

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

}  // namespace
}  // namespace hanabi
