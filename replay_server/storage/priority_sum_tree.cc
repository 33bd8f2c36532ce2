#include "replay_server/storage/priority_sum_tree.h"

#include <algorithm>
#include <cassert>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace hanabi::replay {

PrioritySumTree::PrioritySumTree(int capacity) : capacity_(capacity), leaf_offset_(1) {
  assert(capacity >= 1);
  while (leaf_offset_ < capacity_) leaf_offset_ *= 2;
  nodes_.assign(2 * static_cast<size_t>(leaf_offset_), 0.0);
}

absl::Status PrioritySumTree::Set(int slot, double weight) {
  if (slot < 0 || slot >= capacity_) {
    return absl::InvalidArgumentError(
        absl::StrCat("PrioritySumTree::Set: slot ", slot, " is outside [0, ", capacity_, ")"));
  }
  if (!std::isfinite(weight) || weight < 0.0) {
    return absl::InvalidArgumentError(absl::StrCat("PrioritySumTree::Set: slot ", slot, " weight ",
                                                   weight, " is not a finite non-negative number"));
  }
  const double before = nodes_[leaf_offset_ + slot];
  Store(slot, weight + 0.0);  // + 0.0 turns -0.0 into +0.0
  if (!std::isfinite(Total())) {
    // Finite weights can still sum past the largest double; such a total would make every
    // draw NaN, so the tree keeps what it had.
    Store(slot, before);
    return absl::InvalidArgumentError(
        absl::StrCat("PrioritySumTree::Set: slot ", slot, " weight ", weight,
                     " would make the total overflow"));
  }
  return absl::OkStatus();
}

void PrioritySumTree::Store(int slot, double weight) {
  int node = leaf_offset_ + slot;
  nodes_[node] = weight;
  // Recompute rather than add a delta: each sum is then exact to one rounding of its children.
  for (node /= 2; node >= 1; node /= 2) nodes_[node] = nodes_[2 * node] + nodes_[2 * node + 1];
}

int PrioritySumTree::Find(double mass) const {
  if (!(mass < Total())) return FindLastNonZero();
  int node = 1;
  while (node < leaf_offset_) {
    const double left = nodes_[2 * node];
    const double right = nodes_[2 * node + 1];
    // Only step into a subtree with a non-zero sum: then the leaf reached has a non-zero
    // weight even when rounding in `mass -= left` leaves mass past a subtree's sum.
    if (left > 0.0 && (mass < left || right <= 0.0)) {
      node = 2 * node;
    } else {
      mass -= left;
      node = 2 * node + 1;
    }
  }
  return node - leaf_offset_;
}

int PrioritySumTree::FindLastNonZero() const {
  int node = 1;
  while (node < leaf_offset_) node = nodes_[2 * node + 1] > 0.0 ? 2 * node + 1 : 2 * node;
  return node - leaf_offset_;
}

void PrioritySumTree::Clear() { std::fill(nodes_.begin(), nodes_.end(), 0.0); }

}  // namespace hanabi::replay
