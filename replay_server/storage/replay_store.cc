#include "replay_server/storage/replay_store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "common/base/status_macros.h"
#include "common/wire/episode_validator.h"
#include "spdlog/spdlog.h"

namespace hanabi::replay {

absl::StatusOr<std::unique_ptr<ReplayStore>> ReplayStore::Open(const ReplayStoreOptions& options) {
  std::unique_ptr<ReplayStore> store(new ReplayStore(options));
  if (options.lock) RETURN_IF_ERROR(store->TakeLock());
  return store;
}

ReplayStore::~ReplayStore() {
  log_.reset();
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

absl::Status ReplayStore::TakeLock() {
  const std::string path = options_.path + ".lock";
  if (!options_.read_only) RETURN_IF_ERROR(options_.fs->CreateDirs(DirOf(path)));
  // An audit must not create the lock of a store that does not exist; without a lock file no
  // server can be running on it.
  const int flags = options_.read_only ? O_RDONLY : O_RDWR | O_CREAT;
  lock_fd_ = ::open(path.c_str(), flags | O_CLOEXEC, 0644);
  if (lock_fd_ < 0) {
    if (options_.read_only && errno == ENOENT) return absl::OkStatus();
    return absl::InternalError(absl::StrCat("cannot open ", path, ": ", strerror(errno)));
  }
  // flock: released when the process ends however it ends (SIGKILL included), so a restarted
  // server is never locked out by its dead predecessor.
  if (::flock(lock_fd_, (options_.read_only ? LOCK_SH : LOCK_EX) | LOCK_NB) != 0) {
    const int error = errno;
    char pid[32] = {0};
    (void)!::pread(lock_fd_, pid, sizeof(pid) - 1, 0);
    ::close(lock_fd_);
    lock_fd_ = -1;
    if (error != EWOULDBLOCK) {
      return absl::InternalError(absl::StrCat("cannot lock ", path, ": ", strerror(error)));
    }
    const std::string holder(absl::StripAsciiWhitespace(pid));
    return absl::FailedPreconditionError(absl::StrCat(
        "another replay server", holder.empty() ? "" : absl::StrCat(" (pid ", holder, ")"),
        " uses the store at ", options_.path, " (it holds ", path, ")",
        options_.read_only ? "; list the episodes once it has stopped"
                           : "; two servers on one store would overwrite each other's files"));
  }
  if (!options_.read_only) {
    const std::string mine = absl::StrCat(getpid(), "\n");
    if (::ftruncate(lock_fd_, 0) != 0 ||
        ::pwrite(lock_fd_, mine.data(), mine.size(), 0) != static_cast<ssize_t>(mine.size())) {
      spdlog::warn("cannot write this process's pid into {}: {}", path, strerror(errno));
    }
  }
  return absl::OkStatus();
}

absl::Status ReplayStore::CheckRestored(const StoredEpisode& stored) const {
  hanabi_sad::Episode episode;
  stored.Expand(&episode);
  if (absl::Status s = ValidateEpisode(episode, options_.shape, nullptr); !s.ok()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "it holds an episode this run's game refuses (", s.message(),
        "): a store of another game or method, or a damaged one; move it away or give another "
        "replay.checkpoint_path"));
  }
  return absl::OkStatus();
}

absl::StatusOr<ReplayStore::Restored> ReplayStore::Restore(ReplayBuffer* buffer) {
  Restored restored;
  const std::string& path = options_.path;
  auto check = [this](const StoredEpisode& e) { return CheckRestored(e); };
  const absl::Status from_checkpoint =
      buffer->RestoreCheckpoint(path, options_.fingerprint, check, options_.fs);
  if (from_checkpoint.ok()) {
    restored.from_checkpoint = buffer->size();
  } else if (!absl::IsNotFound(from_checkpoint)) {
    return from_checkpoint;
  }
  if (options_.wal_sync_interval_ms < 0) return restored;
  // The write-ahead log over the checkpoint: what was acknowledged after it.
  const std::string prefix = path + ".wal";
  auto read = WriteAheadLog::ReadAll(
      prefix, options_.fingerprint,
      [&](WriteAheadLog::Record r) -> absl::Status {
        if (absl::Status s = CheckRestored(*r.episode); !s.ok()) {
          return absl::Status(s.code(),
                              absl::StrCat("write-ahead log ", prefix, ": ", s.message()));
        }
        restored.from_log += buffer->RestoreLogged(r.key, r.priority, std::move(r.episode));
        return absl::OkStatus();
      },
      options_.read_only ? WriteAheadLog::ReadMode::kReadOnly : WriteAheadLog::ReadMode::kRepair,
      options_.fs);
  if (!read.ok()) return read.status();
  restored.log = *read;
  // After a clean stop the log adds nothing and the checkpoint's counters are exact; after a
  // crash the log's inserts came after the checkpoint's sample count.
  if (restored.from_log > 0) buffer->RecentreRateLimiter();
  buffer->RestartRateWindow();
  if (options_.read_only) return restored;
  WriteAheadLog::Options log_options;
  log_options.sync_interval = absl::Milliseconds(options_.wal_sync_interval_ms);
  log_options.segment_bytes = options_.log_segment_bytes;
  ASSIGN_OR_RETURN(log_,
                   WriteAheadLog::Open(prefix, options_.fingerprint, log_options, options_.fs));
  // Fold what the log added into a checkpoint, which trims it (segments holding nothing new, as
  // after a clean stop, wait for the next checkpoint: rewriting the whole buffer for them would
  // double a restart's time).
  if (read->records > 0) {
    if (absl::Status s = Checkpoint(*buffer); !s.ok()) {
      spdlog::warn(
          "cannot fold the write-ahead log into a checkpoint ({}); serving on, the log keeps "
          "everything",
          std::string(s.message()));
    }
  }
  return restored;
}

absl::StatusOr<uint64_t> ReplayStore::Log(uint64_t key, double priority,
                                           const StoredEpisode& episode) {
  if (log_ == nullptr) return 0;
  return log_->Append(key, priority, episode);
}

absl::Status ReplayStore::Sync(uint64_t ticket) {
  if (log_ == nullptr) return absl::OkStatus();
  return log_->Sync(ticket);
}

absl::Status ReplayStore::Sync() {
  if (log_ == nullptr) return absl::OkStatus();
  return log_->Sync();
}

void ReplayStore::AddStats(hanabi_sad::ReplayStats* stats) const {
  if (log_ != nullptr) {
    const WriteAheadLog::Size size = log_->size();
    stats->set_log_bytes(size.bytes);
    stats->set_log_segments(size.segments);
    if (absl::Status s = log_->broken(); !s.ok()) stats->set_store_error(std::string(s.message()));
  }
  absl::MutexLock lock(&stats_mu_);
  stats->set_checkpoints_failed(checkpoints_failed_);
  stats->set_checkpoint_failures_in_a_row(failures_in_a_row_);
  stats->set_last_checkpoint_error(last_checkpoint_error_);
}

absl::Status ReplayStore::broken() const {
  if (log_ == nullptr) return absl::OkStatus();
  return log_->broken();
}

absl::Status ReplayStore::Checkpoint(const ReplayBuffer& buffer) {
  if (options_.read_only) {
    return absl::FailedPreconditionError("a read-only store writes no checkpoint");
  }
  absl::MutexLock lock(&checkpoint_mu_);
  const absl::Status s = CheckpointLocked(buffer);
  absl::MutexLock stats(&stats_mu_);
  if (s.ok()) {
    failures_in_a_row_ = 0;
    last_checkpoint_error_.clear();
  } else {
    ++checkpoints_failed_;
    ++failures_in_a_row_;
    last_checkpoint_error_ = std::string(s.message());
  }
  return s;
}

absl::Status ReplayStore::CheckpointLocked(const ReplayBuffer& buffer) {
  RETURN_IF_ERROR(options_.fs->CreateDirs(DirOf(options_.path)));
  // A new log segment first: everything logged in the older ones is in the buffer by now, so
  // in this checkpoint, and they can go once it is durable.
  int64_t segment = 0;
  if (log_ != nullptr) {
    ASSIGN_OR_RETURN(segment, log_->Rotate());
  }
  RETURN_IF_ERROR(buffer.WriteCheckpoint(options_.path, options_.fingerprint, options_.fs));
  if (log_ != nullptr) RETURN_IF_ERROR(log_->DeleteBefore(segment));
  return absl::OkStatus();
}

}  // namespace hanabi::replay
