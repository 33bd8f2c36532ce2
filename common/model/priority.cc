#include "common/model/priority.h"

#include <algorithm>
#include <cmath>

namespace hanabi {

float NStepReward(absl::Span<const float> rewards, int t, int n_step, double gamma) {
  const int length = static_cast<int>(rewards.size());
  const int m = NStepBootstraps(t, length, n_step) ? n_step - 1 : length - 1 - t;
  const float gamma_f = static_cast<float>(gamma);
  float acc = 0;
  for (int s = m; s >= 0; --s) acc = rewards[t + s] + gamma_f * acc;
  return acc;
}

float GammaPowN(double gamma, int n_step) { return static_cast<float>(std::pow(gamma, n_step)); }

float TransitionPriority(float n_step_reward, bool bootstrap, float gamma_pow_n, float next_value,
                         float q_taken) {
  const float target = n_step_reward + (bootstrap ? 1.0f : 0.0f) * gamma_pow_n * next_value;
  return std::abs(target - q_taken);
}

float AggregatePriority(absl::Span<const float> step_priorities, float eta) {
  if (step_priorities.empty()) return 0;
  float max = 0, sum = 0;
  for (float p : step_priorities) {
    max = std::max(max, p);
    sum += p;
  }
  const float one_minus_eta = static_cast<float>(1.0 - eta);
  const float length = static_cast<float>(step_priorities.size());
  return eta * max + one_minus_eta * sum / length;
}

}  // namespace hanabi
