// The prioritized store of whole episodes behind the replay service.
//
// Episodes get increasing keys; key k lives in slot k % capacity, so a full buffer evicts the
// oldest episode (FIFO), and so does one whose bytes would pass max_bytes. Sampling draws
// episodes with probability proportional to priority^alpha (a PrioritySumTree), stratified
// over the batch. An episode is identified by (actor_id, incarnation, sequence) as well, so a
// resent episode is stored once.
//
// Thread-safe: any number of inserting, sampling and updating threads. The lock covers only
// the tree and index updates; episodes are immutable and shared, so copying them for a
// response happens outside it.
#ifndef HANABI_SAD_REPLAY_SERVER_REPLAY_BUFFER_H_
#define HANABI_SAD_REPLAY_SERVER_REPLAY_BUFFER_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "absl/types/span.h"
#include "proto/episode.pb.h"
#include "proto/replay_service.pb.h"
#include "common/files/file_system.h"
#include "replay_server/storage/priority_sum_tree.h"
#include "replay_server/storage/rate_limiter.h"
#include "replay_server/storage/stored_episode.h"

namespace hanabi::replay {

struct ReplayBufferOptions {
  int64_t capacity = 1 << 17;
  double alpha = 0.9;
  int64_t min_size_to_sample = 10000;
  // The rate limiter (rate_limiter.h): 0 off.
  double samples_per_insert = 0;
  double samples_per_insert_tolerance = 1024;
  // Bytes held at most (StoredEpisode::bytes summed); 0: only the capacity bounds it.
  int64_t max_bytes = 0;
  uint64_t seed = 1;
  // The clock of the windowed rates (tests give a fake one).
  std::function<absl::Time()> now = [] { return absl::Now(); };
};

struct SampledEpisode {
  uint64_t key = 0;
  double probability = 0;
  std::shared_ptr<const StoredEpisode> episode;
};

struct InsertOutcome {
  uint64_t key = 0;
  bool duplicate = false;
};

class ReplayBuffer {
 public:
  explicit ReplayBuffer(const ReplayBufferOptions& options);

  // Stores a validated episode with its initial priority, evicting the oldest when full. A new
  // episode first waits while the rate limiter holds inserts back (a resend of a stored one
  // does not): DEADLINE_EXCEEDED once `timeout` has passed, CANCELLED once Close() was called.
  absl::StatusOr<InsertOutcome> Insert(std::shared_ptr<const StoredEpisode> episode,
                                       absl::Duration timeout = absl::InfiniteDuration());

  // Whether `n` more inserts would pass the rate limiter now (always with the limiter off): a
  // caller that must not block may then insert without waiting (barring a race with others).
  bool AdmitsInserts(int n) const;

  // Draws `batch` episodes. Waits while fewer than min_size_to_sample are stored or the rate
  // limiter holds sampling back: DEADLINE_EXCEEDED once `timeout` has passed, CANCELLED once
  // Close() was called. `replay_size` receives the size the draw saw.
  absl::StatusOr<std::vector<SampledEpisode>> Sample(int batch, absl::Duration timeout,
                                                     int64_t* replay_size);

  // Sets new priorities by key. Keys no longer stored are ignored and counted.
  // INVALID_ARGUMENT (nothing applied) for mismatched lengths or a negative or non-finite
  // priority.
  absl::Status UpdatePriorities(absl::Span<const uint64_t> keys,
                                absl::Span<const double> priorities, int64_t* updated,
                                int64_t* ignored);

  // Counts an episode the service rejected, under `reason`.
  void RecordRejection(const std::string& reason);

  // Calls `each` with every stored episode, its key and priority, in slot order, under the
  // buffer's lock (`each` must not call back into the buffer).
  void ForEachEpisode(const std::function<void(uint64_t key, double priority,
                                               const StoredEpisode& episode)>& each) const;

  hanabi_sad::ReplayStats Stats() const;
  int64_t size() const;

  // Wakes every waiting Insert and Sample with CANCELLED; later ones fail at once.
  void Close();

  // Writes every stored episode, key and priority, and the rate limiter's counters (inserted,
  // sampled), to `path` atomically (a temporary file, fsync, rename, directory fsync), tagged
  // with `fingerprint` (what the episodes must match to be restored).
  absl::Status WriteCheckpoint(const std::string& path, const std::string& fingerprint,
                               FileSystem* fs = FileSystem::Posix()) const;
  // Stores an episode read back from the write-ahead log under its logged key and priority,
  // unless the restored checkpoint is newer (its key is below the checkpoint's next key: the
  // checkpoint holds it, or it was evicted before, by count or by bytes) or its slot already
  // holds that key or a newer one (evicted since). Counted as an insert (it was one, after the checkpoint), so the rate
  // limiter's counters go on from where they were. True when stored.
  bool RestoreLogged(uint64_t key, double priority, std::shared_ptr<const StoredEpisode> episode);

  // Measures the windowed rates from now on (after a restore, whose inserts are not a rate).
  void RestartRateWindow();

  // After episodes were restored from the write-ahead log over a checkpoint: the checkpoint's
  // sample count is older than the log's inserts (the learner sampled on meanwhile, and samples
  // are never logged), so with the limiter on it would read as the learner far behind and hold
  // every insert back for up to a checkpoint interval. The sample count is set to where the
  // limiter keeps it, the centre of its band (inserted x samples_per_insert − sampled =
  // samples_per_insert x min_size_to_sample), so both sides go on at once. Nothing happens with
  // the limiter off or before the warm-up is over.
  void RecentreRateLimiter();

  // Loads a checkpoint into an empty buffer, with the rate limiter's counters (so a restarted
  // replay with a full buffer samples at once, as before its restart). NOT_FOUND if there is
  // none; FAILED_PRECONDITION when it was written for another fingerprint or capacity;
  // DATA_LOSS when it is truncated or corrupt; what `check` (when set) returns for an episode
  // (the episode validation of a restore). On error the buffer stays empty.
  absl::Status RestoreCheckpoint(
      const std::string& path, const std::string& fingerprint,
      const std::function<absl::Status(const StoredEpisode&)>& check = nullptr,
      FileSystem* fs = FileSystem::Posix());

 private:
  struct Slot {
    uint64_t key = 0;
    double priority = 0;
    std::shared_ptr<const StoredEpisode> episode;  // null: empty slot
    int64_t bytes = 0;
  };
  static std::string IdentityOf(const hanabi_sad::Episode& e);
  double Weight(double priority) const;
  void StoreLocked(uint64_t key, double priority, std::shared_ptr<const StoredEpisode> e)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Empties slot `slot` (which holds an episode), counting an eviction.
  void EvictLocked(int slot) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Evicts the oldest stored episode (the lowest key); false when empty.
  bool EvictOldestLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  bool ReadyLocked(int batch) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const ReplayBufferOptions options_;
  const RateLimiter limiter_;
  const absl::Time start_;
  mutable absl::Mutex mu_;
  PrioritySumTree tree_ ABSL_GUARDED_BY(mu_);
  std::vector<Slot> slots_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, uint64_t> index_ ABSL_GUARDED_BY(mu_);
  std::mt19937_64 rng_ ABSL_GUARDED_BY(mu_);
  uint64_t next_key_ ABSL_GUARDED_BY(mu_) = 0;
  // The restored checkpoint's next key: RestoreLogged skips what is older.
  uint64_t checkpoint_next_key_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t oldest_key_ ABSL_GUARDED_BY(mu_) = 0;  // no stored key is lower
  int64_t size_ ABSL_GUARDED_BY(mu_) = 0;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  // Counters for Stats().
  int64_t inserted_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t duplicates_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t sampled_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t evicted_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t priority_updates_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t ignored_updates_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t bytes_held_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Duration insert_wait_ ABSL_GUARDED_BY(mu_);  // on the rate limiter
  absl::Duration sample_wait_ ABSL_GUARDED_BY(mu_);
  absl::flat_hash_map<std::string, int64_t> rejected_ ABSL_GUARDED_BY(mu_);
  // The windowed rates: counter snapshots at least a second apart, the oldest the newest one
  // at least kRateWindow old. Every caller measures against that one, so every caller gets a
  // window of at least kRateWindow (once the replay is that old), however often others ask.
  struct RateSnapshot {
    absl::Time at;
    int64_t inserted = 0;
    int64_t sampled = 0;
  };
  mutable std::deque<RateSnapshot> rate_history_ ABSL_GUARDED_BY(mu_);
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_REPLAY_BUFFER_H_
