// Replay priorities as the reference computes them (facebookresearch/hanabi_SAD), shared by
// the learner (new priorities after each update) and the actor (an episode's first priority).
// Torch-free and exact to the reference's float32 constants.
#ifndef HANABI_SAD_COMMON_MODEL_PRIORITY_H_
#define HANABI_SAD_COMMON_MODEL_PRIORITY_H_

#include "absl/types/span.h"

namespace hanabi {

// The reference's eta (rela aggregatePriority), which it passes as float 0.9f.
inline constexpr float kPriorityEta = 0.9f;

// The n-step return's reward part of step t of an episode of rewards.size() steps, the way
// rela's MultiStepBuffer sums it: Horner's rule, newest first, in float32 with float(gamma),
// over the steps t..t+m where m = n-1, or the offset of the episode's last step when that
// comes sooner.
float NStepReward(absl::Span<const float> rewards, int t, int n_step, double gamma);

// Whether step t of an episode of `length` steps bootstraps from step t + n: no terminal step
// among t..t+n-1.
inline bool NStepBootstraps(int t, int length, int n_step) { return length - 1 - t >= n_step; }

// One transition's priority (R2D2Agent.compute_priority):
// |reward + bootstrap * gamma_pow_n * next_value - q_taken|, in float32, with gamma_pow_n the
// float32 rounding of gamma^n computed in double.
float TransitionPriority(float n_step_reward, bool bootstrap, float gamma_pow_n, float next_value,
                         float q_taken);

// gamma^n in double, rounded to float32 (the reference: python's gamma ** n times a float
// tensor).
float GammaPowN(double gamma, int n_step);

// A sequence's priority from its per-step priorities (rela aggregatePriority):
// eta * max_t p_t + (1 - eta) * sum_t p_t / length, with (1 - eta) evaluated in double and
// rounded to float, as the reference does. `step_priorities` holds the sequence's valid steps.
float AggregatePriority(absl::Span<const float> step_priorities, float eta = kPriorityEta);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_PRIORITY_H_
