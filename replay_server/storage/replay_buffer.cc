#include "replay_server/storage/replay_buffer.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/files/byte_io.h"
#include "common/files/checksummed_file.h"

namespace hanabi::replay {
namespace {

// The last byte is the format's version: 2 adds the rate limiter's counters (inserted,
// sampled) after the entry count; version 1 files are still read (counters from zero).
constexpr char kMagic[8] = {'H', 'S', 'A', 'D', 'R', 'P', 'L', 2};
constexpr char kMagicV1 = 1;
// Keeps every episode sampleable: a priority of 0 would make an all-zero buffer unsampleable.
constexpr double kMinPriority = 1e-8;
constexpr absl::Duration kRateWindow = absl::Seconds(10);

}  // namespace

ReplayBuffer::ReplayBuffer(const ReplayBufferOptions& options)
    : options_(options),
      limiter_({options.samples_per_insert, options.samples_per_insert_tolerance,
                options.min_size_to_sample}),
      start_(options_.now()),
      tree_(static_cast<int>(options.capacity)),
      slots_(options.capacity),
      rng_(options.seed) {
  rate_history_.push_back({start_, 0, 0});
}

std::string ReplayBuffer::IdentityOf(const hanabi_sad::Episode& e) {
  // The actor_id's length first: an id may hold any character.
  return absl::StrCat(e.actor_id().size(), ":", e.actor_id(), "#", e.incarnation(), "#",
                      e.sequence());
}

double ReplayBuffer::Weight(double priority) const {
  return std::pow(std::max(priority, kMinPriority), options_.alpha);
}

void ReplayBuffer::EvictLocked(int slot) {
  Slot& s = slots_[slot];
  index_.erase(IdentityOf(s.episode->rest));
  bytes_held_ -= s.bytes;
  s.episode = nullptr;
  s.bytes = 0;
  ++evicted_;
  --size_;
  (void)tree_.Set(slot, 0);
}

bool ReplayBuffer::EvictOldestLocked() {
  // Keys are given in order and slots hold key % capacity, so the oldest is the first stored
  // key from oldest_key_ on (keys can be missing: a log's gaps, a restore).
  for (; size_ > 0 && oldest_key_ < next_key_; ++oldest_key_) {
    const int slot = static_cast<int>(oldest_key_ % options_.capacity);
    if (slots_[slot].episode != nullptr && slots_[slot].key == oldest_key_) {
      EvictLocked(slot);
      ++oldest_key_;
      return true;
    }
  }
  return false;
}

void ReplayBuffer::StoreLocked(uint64_t key, double priority,
                               std::shared_ptr<const StoredEpisode> e) {
  const int slot = static_cast<int>(key % options_.capacity);
  Slot& s = slots_[slot];
  if (s.episode != nullptr) EvictLocked(slot);
  // The byte budget: the oldest go first (which may include what the slot held).
  while (options_.max_bytes > 0 && size_ > 0 && bytes_held_ + e->bytes > options_.max_bytes &&
         EvictOldestLocked()) {
  }
  if (size_ == 0) oldest_key_ = key;
  oldest_key_ = std::min(oldest_key_, key);
  s.key = key;
  s.priority = priority;
  s.bytes = e->bytes;
  index_[IdentityOf(e->rest)] = key;
  s.episode = std::move(e);
  bytes_held_ += s.bytes;
  ++size_;
  (void)tree_.Set(slot, Weight(priority));  // a valid slot and a finite weight >= 0
}

absl::StatusOr<InsertOutcome> ReplayBuffer::Insert(std::shared_ptr<const StoredEpisode> episode,
                                                   absl::Duration timeout) {
  const std::string identity = IdentityOf(episode->rest);
  absl::MutexLock lock(&mu_);
  if (closed_) return absl::CancelledError("the replay server is shutting down");
  if (auto it = index_.find(identity); it != index_.end()) {
    ++duplicates_;
    return InsertOutcome{it->second, true};
  }
  if (!limiter_.CanInsert(inserted_, sampled_, size_)) {
    auto admitted = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return closed_ || limiter_.CanInsert(inserted_, sampled_, size_);
    };
    const absl::Time wait_start = absl::Now();
    const bool ok = mu_.AwaitWithTimeout(absl::Condition(&admitted), timeout);
    insert_wait_ += absl::Now() - wait_start;
    if (!ok) {
      return absl::DeadlineExceededError(absl::StrCat(
          "the rate limiter holds inserts back: ", sampled_, " sampled for ", inserted_,
          " inserted, target ", options_.samples_per_insert, " samples per insert"));
    }
    if (closed_) return absl::CancelledError("the replay server is shutting down");
    // Another stream may have stored the same episode while this one waited.
    if (auto it = index_.find(identity); it != index_.end()) {
      ++duplicates_;
      return InsertOutcome{it->second, true};
    }
  }
  const uint64_t key = next_key_++;
  const double priority = episode->rest.initial_priority();
  StoreLocked(key, priority, std::move(episode));
  ++inserted_;
  return InsertOutcome{key, false};
}

bool ReplayBuffer::AdmitsInserts(int n) const {
  if (!limiter_.enabled()) return true;
  absl::MutexLock lock(&mu_);
  return limiter_.CanInsert(inserted_ + n - 1, sampled_, size_);
}

bool ReplayBuffer::ReadyLocked(int batch) const {
  if (closed_) return true;
  return tree_.Total() > 0 && limiter_.CanSample(inserted_, sampled_, size_, batch);
}

absl::StatusOr<std::vector<SampledEpisode>> ReplayBuffer::Sample(int batch, absl::Duration timeout,
                                                                 int64_t* replay_size) {
  if (batch < 1) return absl::InvalidArgumentError("batch_size must be at least 1");
  std::vector<SampledEpisode> out;
  out.reserve(batch);
  {
    absl::MutexLock lock(&mu_);
    auto ready = [this, batch]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return ReadyLocked(batch); };
    if (!ReadyLocked(batch)) {
      const absl::Time wait_start = absl::Now();
      const bool ok = mu_.AwaitWithTimeout(absl::Condition(&ready), timeout);
      sample_wait_ += absl::Now() - wait_start;
      if (!ok) {
        return absl::DeadlineExceededError(absl::StrCat(
            "replay holds ", size_, " episodes; sampling waits for ", options_.min_size_to_sample,
            limiter_.enabled() ? " and for inserts (the rate limiter)" : ""));
      }
    }
    if (closed_) return absl::CancelledError("the replay server is shutting down");
    const double total = tree_.Total();
    for (int slot : tree_.SampleStratified(batch, rng_)) {
      const Slot& s = slots_[slot];
      out.push_back({s.key, tree_.Get(slot) / total, s.episode});
    }
    sampled_ += batch;
    if (replay_size != nullptr) *replay_size = size_;
  }
  return out;
}

absl::Status ReplayBuffer::UpdatePriorities(absl::Span<const uint64_t> keys,
                                            absl::Span<const double> priorities, int64_t* updated,
                                            int64_t* ignored) {
  if (keys.size() != priorities.size()) {
    return absl::InvalidArgumentError(absl::StrCat("UpdatePriorities has ", keys.size(),
                                                   " keys but ", priorities.size(), " priorities"));
  }
  for (size_t i = 0; i < priorities.size(); ++i) {
    if (!std::isfinite(priorities[i]) || priorities[i] < 0) {
      return absl::InvalidArgumentError(absl::StrCat("priority ", priorities[i], " of key ",
                                                     keys[i], " must be finite and >= 0"));
    }
  }
  int64_t done = 0;
  int64_t skipped = 0;
  absl::MutexLock lock(&mu_);
  for (size_t i = 0; i < keys.size(); ++i) {
    const int slot = static_cast<int>(keys[i] % options_.capacity);
    Slot& s = slots_[slot];
    if (s.episode == nullptr || s.key != keys[i]) {
      ++skipped;
      continue;
    }
    s.priority = priorities[i];
    (void)tree_.Set(slot, Weight(priorities[i]));
    ++done;
  }
  priority_updates_ += done;
  ignored_updates_ += skipped;
  if (updated != nullptr) *updated = done;
  if (ignored != nullptr) *ignored = skipped;
  return absl::OkStatus();
}

void ReplayBuffer::RecordRejection(const std::string& reason) {
  absl::MutexLock lock(&mu_);
  ++rejected_[reason];
}

int64_t ReplayBuffer::size() const {
  absl::MutexLock lock(&mu_);
  return size_;
}

void ReplayBuffer::ForEachEpisode(
    const std::function<void(uint64_t key, double priority, const StoredEpisode& episode)>& each)
    const {
  absl::MutexLock lock(&mu_);
  for (const Slot& s : slots_) {
    if (s.episode != nullptr) each(s.key, s.priority, *s.episode);
  }
}

hanabi_sad::ReplayStats ReplayBuffer::Stats() const {
  hanabi_sad::ReplayStats stats;
  const absl::Time now = options_.now();
  absl::MutexLock lock(&mu_);
  if (now - rate_history_.back().at >= absl::Seconds(1)) {
    rate_history_.push_back({now, inserted_, sampled_});
  }
  while (rate_history_.size() > 1 && now - rate_history_[1].at >= kRateWindow) {
    rate_history_.pop_front();
  }
  const RateSnapshot& base = rate_history_.front();
  const double window = absl::ToDoubleSeconds(now - base.at);
  stats.set_insert_rate(window > 0 ? (inserted_ - base.inserted) / window : 0.0);
  stats.set_sample_rate(window > 0 ? (sampled_ - base.sampled) / window : 0.0);
  stats.set_size(size_);
  stats.set_capacity(options_.capacity);
  stats.set_inserted(inserted_);
  stats.set_duplicates(duplicates_);
  stats.set_sampled(sampled_);
  stats.set_evicted(evicted_);
  for (const auto& [reason, count] : rejected_) (*stats.mutable_rejected())[reason] = count;
  stats.set_priority_updates(priority_updates_);
  stats.set_ignored_priority_updates(ignored_updates_);
  stats.set_bytes_held(bytes_held_);
  stats.set_samples_per_insert(inserted_ > 0 ? static_cast<double>(sampled_) / inserted_ : 0.0);
  stats.set_uptime_s(absl::ToDoubleSeconds(now - start_));
  stats.set_insert_wait_s(absl::ToDoubleSeconds(insert_wait_));
  stats.set_sample_wait_s(absl::ToDoubleSeconds(sample_wait_));
  return stats;
}

void ReplayBuffer::Close() {
  absl::MutexLock lock(&mu_);
  closed_ = true;
}

absl::Status ReplayBuffer::WriteCheckpoint(const std::string& path, const std::string& fingerprint,
                                           FileSystem* fs) const {
  // Take the entries under the lock (shared pointers: cheap), write them outside it, one
  // episode at a time.
  std::vector<Slot> entries;
  uint64_t next_key;
  int64_t inserted, sampled;
  {
    absl::MutexLock lock(&mu_);
    next_key = next_key_;
    inserted = inserted_;
    sampled = sampled_;
    entries.reserve(size_);
    for (const Slot& s : slots_) {
      if (s.episode != nullptr) entries.push_back(s);
    }
  }
  ASSIGN_OR_RETURN(auto file, ChecksummedFileWriter::Create(path, fs));
  std::string header(kMagic, sizeof(kMagic));
  PutValue<uint32_t>(&header, static_cast<uint32_t>(fingerprint.size()));
  header += fingerprint;
  PutValue<uint64_t>(&header, static_cast<uint64_t>(options_.capacity));
  PutValue<uint64_t>(&header, next_key);
  PutValue<uint64_t>(&header, entries.size());
  PutValue<int64_t>(&header, inserted);
  PutValue<int64_t>(&header, sampled);
  RETURN_IF_ERROR(file->Append(header));
  for (const Slot& slot : entries) {
    const std::string bytes = slot.episode->Serialize();
    std::string head;
    PutValue<uint64_t>(&head, slot.key);
    PutValue<double>(&head, slot.priority);
    PutValue<uint32_t>(&head, static_cast<uint32_t>(bytes.size()));
    RETURN_IF_ERROR(file->Append(head));
    RETURN_IF_ERROR(file->Append(bytes));
  }
  return file->Commit();
}

bool ReplayBuffer::RestoreLogged(uint64_t key, double priority,
                                 std::shared_ptr<const StoredEpisode> episode) {
  absl::MutexLock lock(&mu_);
  // Every key below the checkpoint's next key is in the checkpoint or was evicted before it
  // (by the capacity or the byte budget): a record of the log older than the checkpoint
  // (a segment whose removal a crash undid) must not come back, nor evict newer ones.
  if (key < checkpoint_next_key_) return false;
  const Slot& slot = slots_[key % options_.capacity];
  if (slot.episode != nullptr && slot.key >= key) return false;
  if (index_.contains(IdentityOf(episode->rest))) return false;
  StoreLocked(key, priority, std::move(episode));
  next_key_ = std::max(next_key_, key + 1);
  ++inserted_;
  return true;
}

namespace {

// What a checkpoint's header holds (ReplayBuffer::Checkpoint writes it).
struct CheckpointHeader {
  bool has_counters = false;  // version 2: the rate limiter's counters follow the count
  std::string fingerprint;
  uint64_t capacity = 0, next_key = 0, count = 0;
  int64_t inserted = 0, sampled = 0;
};

struct CheckpointEntry {
  uint64_t key = 0;
  double priority = 0;
  std::shared_ptr<const StoredEpisode> episode;
};

// The file is read once, front to back, and its CRC is known only at the end: a fault found
// on the way is reported as the damage it is when the CRC fails too (a truncated file cut
// inside an entry is "truncated", not "entry 7 is cut short").
absl::Status Corrupt(ChecksummedFileReader& in, const std::string& path, absl::string_view what) {
  return absl::DataLossError(absl::StrCat(
      "replay checkpoint ", path,
      " is corrupt: ", in.Intact() ? what : "checksum mismatch (truncated or damaged)"));
}

absl::StatusOr<CheckpointHeader> ReadCheckpointHeader(ChecksummedFileReader& in,
                                                      const std::string& path) {
  std::string magic;
  if (!in.Take(sizeof(kMagic), &magic) ||
      std::memcmp(magic.data(), kMagic, sizeof(kMagic) - 1) != 0 ||
      (magic.back() != kMagic[sizeof(kMagic) - 1] && magic.back() != kMagicV1)) {
    return absl::DataLossError(absl::StrCat("replay checkpoint ", path,
                                            " is corrupt: not a replay checkpoint (bad magic)"));
  }
  CheckpointHeader h;
  h.has_counters = magic.back() != kMagicV1;
  uint32_t fp_len;
  if (!in.TakeValue(&fp_len) || !in.Take(fp_len, &h.fingerprint) || !in.TakeValue(&h.capacity) ||
      !in.TakeValue(&h.next_key) || !in.TakeValue(&h.count) ||
      (h.has_counters && (!in.TakeValue(&h.inserted) || !in.TakeValue(&h.sampled)))) {
    return Corrupt(in, path, "short header");
  }
  return h;
}

// The header's game and capacity against this buffer's.
absl::Status CheckCheckpointFits(ChecksummedFileReader& in, const std::string& path,
                                 const CheckpointHeader& h, const std::string& fingerprint,
                                 int64_t capacity) {
  // A damaged header must not pass for another game's or capacity's checkpoint.
  const bool other = h.fingerprint != fingerprint || h.capacity != static_cast<uint64_t>(capacity);
  if (other && !in.Intact()) return Corrupt(in, path, "short header");
  if (h.fingerprint != fingerprint) {
    return absl::FailedPreconditionError(
        absl::StrCat("replay checkpoint ", path, " was written for another game or config (",
                     h.fingerprint, "); this server runs ", fingerprint));
  }
  if (h.capacity != static_cast<uint64_t>(capacity)) {
    return absl::FailedPreconditionError(absl::StrCat("replay checkpoint ", path, " has capacity ",
                                                      h.capacity, ", this server ", capacity));
  }
  // At most one entry per slot; the count also bounds what is reserved for the entries.
  if (h.count > h.capacity) {
    return Corrupt(in, path, absl::StrCat(h.count, " entries for a capacity of ", h.capacity));
  }
  return absl::OkStatus();
}

// The header's `count` entries, each parsed and checked; then nothing may follow.
absl::StatusOr<std::vector<CheckpointEntry>> ReadCheckpointEntries(
    ChecksummedFileReader& in, const std::string& path, const CheckpointHeader& h,
    const std::function<absl::Status(const StoredEpisode&)>& check) {
  std::vector<CheckpointEntry> entries;
  entries.reserve(h.count);
  std::string bytes;
  for (uint64_t i = 0; i < h.count; ++i) {
    CheckpointEntry e;
    uint32_t len;
    if (!in.TakeValue(&e.key) || !in.TakeValue(&e.priority) || !in.TakeValue(&len) ||
        !in.Take(len, &bytes)) {
      return Corrupt(in, path, absl::StrCat("entry ", i, " of ", h.count, " is cut short"));
    }
    auto parsed = StoredEpisode::Parse(bytes);
    if (!parsed.ok()) {
      return Corrupt(in, path, absl::StrCat("entry ", i, ": ", parsed.status().message()));
    }
    e.episode = *std::move(parsed);
    if (check) {
      if (absl::Status s = check(*e.episode); !s.ok()) {
        if (!in.Intact()) return Corrupt(in, path, "");
        return absl::Status(s.code(), absl::StrCat("replay checkpoint ", path, ", entry ", i,
                                                   " (key ", e.key, "): ", s.message()));
      }
    }
    if (e.key >= h.next_key || !std::isfinite(e.priority) || e.priority < 0) {
      return Corrupt(in, path, absl::StrCat("entry ", i, " has an impossible key or priority"));
    }
    entries.push_back(std::move(e));
  }
  if (in.remaining() > 0) return Corrupt(in, path, "trailing bytes");
  if (!in.Intact()) return Corrupt(in, path, "");
  return entries;
}

}  // namespace

absl::Status ReplayBuffer::RestoreCheckpoint(
    const std::string& path, const std::string& fingerprint,
    const std::function<absl::Status(const StoredEpisode&)>& check, FileSystem* fs) {
  auto opened = ChecksummedFileReader::Open(path, fs);
  if (!opened.ok()) {
    if (absl::IsNotFound(opened.status()))
      return absl::NotFoundError(absl::StrCat("no checkpoint at ", path));
    return opened.status();
  }
  ChecksummedFileReader& in = **opened;
  ASSIGN_OR_RETURN(const CheckpointHeader header, ReadCheckpointHeader(in, path));
  RETURN_IF_ERROR(CheckCheckpointFits(in, path, header, fingerprint, options_.capacity));
  ASSIGN_OR_RETURN(std::vector<CheckpointEntry> entries,
                   ReadCheckpointEntries(in, path, header, check));
  if (header.inserted < 0 || header.sampled < 0) {
    return Corrupt(in, path, "negative rate limiter counters");
  }

  absl::MutexLock lock(&mu_);
  if (size_ != 0) return absl::FailedPreconditionError("restore needs an empty replay buffer");
  next_key_ = header.next_key;  // first: the byte budget's evictions look below it
  checkpoint_next_key_ = header.next_key;
  for (CheckpointEntry& e : entries) StoreLocked(e.key, e.priority, std::move(e.episode));
  // A version 1 file has no counters: inserted as many as it holds, none sampled.
  inserted_ = header.has_counters ? header.inserted : size_;
  sampled_ = header.has_counters ? header.sampled : 0;
  rate_history_.assign(1, {options_.now(), inserted_, sampled_});
  return absl::OkStatus();
}

void ReplayBuffer::RecentreRateLimiter() {
  absl::MutexLock lock(&mu_);
  if (!limiter_.enabled() || size_ < options_.min_size_to_sample) return;
  const double s = options_.samples_per_insert;
  sampled_ = std::max<int64_t>(
      0, std::llround(inserted_ * s - s * static_cast<double>(options_.min_size_to_sample)));
  rate_history_.assign(1, {options_.now(), inserted_, sampled_});
}

void ReplayBuffer::RestartRateWindow() {
  absl::MutexLock lock(&mu_);
  rate_history_.assign(1, {options_.now(), inserted_, sampled_});
}

}  // namespace hanabi::replay
