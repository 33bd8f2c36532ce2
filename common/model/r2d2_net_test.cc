#include "common/model/r2d2_net.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

// Every action legal, for inputs of shape [T, B, *].
torch::Tensor AllLegal(int64_t t, int64_t b) { return torch::ones({t, b, 6}); }

R2d2Options Small(int64_t aux = 0) {
  R2d2Options o;
  o.observation_size = 17;
  o.num_actions = 6;
  o.hidden_size = 32;
  o.aux_slots = aux;
  return o;
}

TEST(R2d2NetTest, OutputShapes) {
  torch::manual_seed(1);
  auto net = CreateR2d2Net(Small(/*aux=*/4));
  ASSERT_TRUE(net.ok());
  const auto out =
      (*net)->Forward(torch::randn({5, 3, 17}), (*net)->InitialHidden(3), AllLegal(5, 3));
  EXPECT_EQ(out.q.sizes(), (std::vector<int64_t>{5, 3, 6}));
  EXPECT_EQ(out.value.sizes(), (std::vector<int64_t>{5, 3}));
  EXPECT_EQ(out.aux_logits.sizes(), (std::vector<int64_t>{5, 3, 4, 3}));
  EXPECT_EQ(out.hidden.h.sizes(), (std::vector<int64_t>{2, 3, 32}));
  const auto no_aux = (*CreateR2d2Net(Small()))
                          ->Forward(torch::randn({1, 2, 17}),
                                    (*CreateR2d2Net(Small()))->InitialHidden(2), AllLegal(1, 2));
  EXPECT_FALSE(no_aux.aux_logits.defined());
}

TEST(R2d2NetTest, DuelingHeadsAverageToTheValue) {
  torch::manual_seed(2);
  R2d2Net net = *CreateR2d2Net(Small());
  const auto out = net->Forward(torch::randn({4, 2, 17}), net->InitialHidden(2), AllLegal(4, 2));
  EXPECT_TRUE(torch::allclose(out.q.mean(-1), out.value, 1e-5, 1e-6));
}

TEST(R2d2NetTest, DuelingAveragesTheMaskedAdvantageOverAllActions) {
  // The reference's R2D2Net._duel: q = v + a*legal - sum(a*legal)/A, so an illegal action's
  // advantage counts as 0 in the mean and its q is v - mean.
  torch::manual_seed(4);
  R2d2Net net = *CreateR2d2Net(Small());
  torch::Tensor legal = AllLegal(1, 2);
  legal[0][0][1] = 0;
  legal[0][0][4] = 0;
  const auto out = net->Forward(torch::randn({1, 2, 17}), net->InitialHidden(2), legal);
  const torch::Tensor masked = out.advantage * legal;
  const torch::Tensor expected =
      out.value.unsqueeze(-1) + masked - masked.sum(-1, /*keepdim=*/true) / 6;
  EXPECT_TRUE(torch::allclose(out.q, expected, 1e-6, 1e-6));
  EXPECT_NEAR(out.q[0][0][1].item<float>(),
              (out.value[0][0] - masked[0][0].sum() / 6).item<float>(), 1e-6);
}

TEST(R2d2NetTest, OneStepActingEqualsTheFullEpisodeUnroll) {
  torch::manual_seed(3);
  R2d2Net net = *CreateR2d2Net(Small(/*aux=*/2));
  const torch::Tensor obs = torch::randn({7, 3, 17});
  const auto full = net->Forward(obs, net->InitialHidden(3), AllLegal(7, 3));
  R2d2Hidden hidden = net->InitialHidden(3);
  for (int64_t t = 0; t < 7; ++t) {
    const auto step = net->Forward(obs.slice(0, t, t + 1), hidden, AllLegal(1, 3));
    hidden = step.hidden;
    EXPECT_TRUE(torch::allclose(step.q[0], full.q[t], 1e-5, 1e-5)) << "step " << t;
    EXPECT_TRUE(torch::allclose(step.aux_logits[0], full.aux_logits[t], 1e-5, 1e-5));
  }
  EXPECT_TRUE(torch::allclose(hidden.h, full.hidden.h, 1e-5, 1e-5));
}

TEST(R2d2NetTest, GreedyActionsNeverPickAnIllegalAction) {
  const torch::Tensor q = torch::tensor({{5.0f, 1.0f, 3.0f}, {-1.0f, -2.0f, 100.0f}});
  const torch::Tensor legal = torch::tensor({{0.0f, 1.0f, 1.0f}, {0.0f, 1.0f, 0.0f}});
  const torch::Tensor greedy = GreedyActions(q, legal);
  EXPECT_EQ(greedy[0].item<int64_t>(), 2);
  EXPECT_EQ(greedy[1].item<int64_t>(), 1);
  // Ties go to the first legal index; a row with nothing legal (padding) gives 0.
  EXPECT_EQ(
      GreedyActions(torch::tensor({{2.0f, 7.0f, 7.0f}}), torch::ones({1, 3}))[0].item<int64_t>(),
      1);
  EXPECT_EQ(GreedyActions(torch::tensor({{2.0f, 7.0f}}), torch::zeros({1, 2}))[0].item<int64_t>(),
            0);
}

TEST(R2d2NetTest, ThePapersNetworkHasAbout18MegabytesOfWeights) {
  R2d2Options paper;
  paper.observation_size = 838;
  paper.num_actions = 21;
  R2d2Net net = *CreateR2d2Net(paper);
  int64_t count = 0;
  for (const auto& p : net->parameters()) count += p.numel();
  EXPECT_EQ(count, paper.NumParameters());
  EXPECT_NEAR(count * 4 / 1e6, 18.6, 0.5);
}

TEST(R2d2NetTest, BadOptionsAndShapesAreNamed) {
  R2d2Options o = Small();
  o.hidden_size = 0;
  EXPECT_THAT(CreateR2d2Net(o).status().message(), HasSubstr("'hidden_size' is 0"));
  o = Small();
  o.aux_slots = -1;
  EXPECT_THAT(o.Validate().message(), HasSubstr("'aux_slots'"));
  EXPECT_THAT(CheckObservationShape(Small(), torch::zeros({2, 3, 838})).message(),
              HasSubstr("[2, 3, 838] does not fit the network, which takes [T, B, 17]"));
  EXPECT_TRUE(CheckObservationShape(Small(), torch::zeros({2, 3, 17})).ok());
}

}  // namespace
}  // namespace hanabi
