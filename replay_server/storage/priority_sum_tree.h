// A sum tree over a fixed number of slots, the index behind prioritized experience replay:
// a slot is sampled with probability weight / Total().
//
// The caller stores one non-negative weight per slot (priorities already raised to the power
// alpha; the tree knows nothing of alpha or of what a slot holds). Set, Find and sampling take
// O(log capacity); Total is O(1). Every ancestor of a changed slot is recomputed as the sum of
// its two children rather than adjusted by a delta, so no rounding error accumulates however
// many updates are made: Total() is always the tree's sum of the current weights.
//
// Not thread-safe: the caller serialises every call (including const ones against a Set).
#ifndef HANABI_SAD_REPLAY_SERVER_PRIORITY_SUM_TREE_H_
#define HANABI_SAD_REPLAY_SERVER_PRIORITY_SUM_TREE_H_

#include <cmath>
#include <random>
#include <vector>

#include "absl/status/status.h"

namespace hanabi::replay {

class PrioritySumTree {
 public:
  // A tree of `capacity` (>= 1, any value) slots, every weight 0.
  explicit PrioritySumTree(int capacity);

  int capacity() const { return capacity_; }

  // Sets the weight of `slot`. INVALID_ARGUMENT, naming the slot and the value, when `slot` is
  // outside [0, capacity()), `weight` is negative, NaN or infinite, or the total would pass the
  // largest double; the tree is then unchanged.
  absl::Status Set(int slot, double weight);

  // The weight of `slot`, which must be in [0, capacity()).
  double Get(int slot) const { return nodes_[leaf_offset_ + slot]; }

  // The sum of every weight.
  double Total() const { return nodes_[1]; }

  // The slot that holds probability mass `mass`. For 0 <= mass < Total() it is the slot i with
  // prefix(i) <= mass < prefix(i) + Get(i), prefix(i) being the sum of the weights before slot
  // i; for mass >= Total() (as rounding in a caller's draw can give) it is the last slot with a
  // non-zero weight. A slot of weight 0 is never returned. Precondition: Total() > 0.
  int Find(double mass) const;

  // Stratified sampling: splits [0, Total()) into `batch` equal segments and draws one mass
  // uniformly in each, returning the `batch` slots Find gives for them, segment 0 first (so the
  // slots are in non-decreasing order). `rng` is any uniform random bit generator, e.g.
  // std::mt19937_64. Preconditions: Total() > 0, batch >= 1.
  template <typename URBG>
  std::vector<int> SampleStratified(int batch, URBG& rng) const;

  // Sets every weight to 0.
  void Clear();

 private:
  // The last slot with a non-zero weight (Total() > 0).
  int FindLastNonZero() const;
  // Sets the leaf and recomputes its ancestors.
  void Store(int slot, double weight);

  int capacity_;
  // Leaves are padded to a power of two so that the left-to-right order of the leaves is the
  // slot order, which Find's prefix semantics need; the padding leaves stay 0.
  int leaf_offset_;
  // Heap layout: node 1 is the root, node k has children 2k and 2k + 1, slot s is node
  // leaf_offset_ + s. Node 0 is unused.
  std::vector<double> nodes_;
};

template <typename URBG>
std::vector<int> PrioritySumTree::SampleStratified(int batch, URBG& rng) const {
  std::vector<int> slots;
  slots.reserve(batch);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double total = Total();
  const double segment = total / batch;
  for (int i = 0; i < batch; ++i) {
    const double lo = i * segment;
    const double hi = (i + 1 == batch) ? total : (i + 1) * segment;
    double mass = lo + (hi - lo) * unit(rng);
    // lo + (hi - lo) * u can round up to hi; keep each draw inside its own segment.
    if (mass >= hi && hi > lo) mass = std::nextafter(hi, lo);
    slots.push_back(Find(mass));
  }
  return slots;
}

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_PRIORITY_SUM_TREE_H_
