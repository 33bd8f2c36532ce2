#include "learner/importance_weights.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace hanabi::learner {

absl::StatusOr<std::vector<double>> ImportanceWeights(absl::Span<const double> probabilities,
                                                      int64_t replay_size, double beta) {
  if (probabilities.empty()) return absl::InvalidArgumentError("empty batch");
  if (replay_size < 1) {
    return absl::InvalidArgumentError(absl::StrCat("replay size ", replay_size, " must be >= 1"));
  }
  if (!(beta >= 0 && beta <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat("beta ", beta, " must be in [0, 1]"));
  }
  std::vector<double> w;
  w.reserve(probabilities.size());
  for (double p : probabilities) {
    if (!(p > 0 && p <= 1)) {
      return absl::InvalidArgumentError(absl::StrCat("probability ", p, " must be in (0, 1]"));
    }
    w.push_back(std::pow(static_cast<double>(replay_size) * p, -beta));
  }
  const double largest = *std::max_element(w.begin(), w.end());
  for (double& x : w) x /= largest;
  return w;
}

}  // namespace hanabi::learner
