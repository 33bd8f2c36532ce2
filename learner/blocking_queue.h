// A bounded, closable blocking queue between threads. Push waits while full, Pop while empty;
// Close() wakes every waiter, after which Push refuses and Pop drains what is left.
#ifndef HANABI_SAD_LEARNER_BLOCKING_QUEUE_H_
#define HANABI_SAD_LEARNER_BLOCKING_QUEUE_H_

#include <cstddef>
#include <deque>
#include <optional>
#include <utility>

#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"

namespace hanabi {

template <typename T>
class BlockingQueue {
 public:
  explicit BlockingQueue(size_t capacity) : capacity_(capacity) {}

  // False when the queue was closed (the item is dropped) or `timeout` passed while full.
  bool Push(T item, absl::Duration timeout = absl::InfiniteDuration()) {
    absl::MutexLock lock(&mu_);
    auto room = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return closed_ || items_.size() < capacity_;
    };
    if (!mu_.AwaitWithTimeout(absl::Condition(&room), timeout) || closed_) return false;
    items_.push_back(std::move(item));
    return true;
  }

  // The oldest item; nullopt once closed and drained, or after `timeout` with nothing.
  std::optional<T> Pop(absl::Duration timeout = absl::InfiniteDuration()) {
    absl::MutexLock lock(&mu_);
    auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return closed_ || !items_.empty(); };
    mu_.AwaitWithTimeout(absl::Condition(&ready), timeout);
    if (items_.empty()) return std::nullopt;
    T item = std::move(items_.front());
    items_.pop_front();
    return item;
  }

  void Close() {
    absl::MutexLock lock(&mu_);
    closed_ = true;
  }

  // Whether Close() was called (a Pop that returned nullopt: drained, rather than timed out).
  bool closed() const {
    absl::MutexLock lock(&mu_);
    return closed_;
  }

  size_t size() const {
    absl::MutexLock lock(&mu_);
    return items_.size();
  }

 private:
  const size_t capacity_;
  mutable absl::Mutex mu_;
  std::deque<T> items_ ABSL_GUARDED_BY(mu_);
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

}  // namespace hanabi

#endif  // HANABI_SAD_LEARNER_BLOCKING_QUEUE_H_
