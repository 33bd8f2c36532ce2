#include "tests/crashing_file_system.h"

#include <algorithm>
#include <cstring>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"

namespace hanabi::test_support {
namespace {

// Applies an append of `bytes` at `at` to `content`: a gap before it reads as zeros.
void Apply(std::string* content, uint64_t at, absl::string_view bytes) {
  if (content->size() < at + bytes.size()) content->resize(at + bytes.size(), '\0');
  std::memcpy(content->data() + at, bytes.data(), bytes.size());
}

class MemoryReader final : public ReadableFile {
 public:
  explicit MemoryReader(std::string data) : data_(std::move(data)) {}
  absl::StatusOr<size_t> Read(char* out, size_t n) override {
    const size_t got = std::min(n, data_.size() - at_);
    std::memcpy(out, data_.data() + at_, got);
    at_ += got;
    return got;
  }
  uint64_t size() const override { return data_.size(); }

 private:
  const std::string data_;
  size_t at_ = 0;
};

}  // namespace

class CrashingFileSystem::File final : public WritableFile {
 public:
  File(CrashingFileSystem* fs, int inode) : fs_(fs), inode_(inode) {}
  absl::Status Append(absl::string_view data) override { return fs_->AppendTo(inode_, data); }
  absl::Status Sync() override { return fs_->SyncInode(inode_); }
  absl::Status Truncate(uint64_t size) override {
    absl::MutexLock lock(&fs_->mu_);
    RETURN_IF_ERROR(fs_->Operation());
    return fs_->TruncateInode(inode_, size);
  }
  uint64_t size() const override {
    absl::MutexLock lock(&fs_->mu_);
    return fs_->inodes_[inode_].data.size();
  }

 private:
  CrashingFileSystem* const fs_;
  const int inode_;
};

CrashingFileSystem::CrashingFileSystem(int64_t budget) : budget_(budget) {}

CrashingFileSystem::CrashingFileSystem(const Disk& disk, int64_t budget) : budget_(budget) {
  absl::MutexLock lock(&mu_);
  for (const auto& [path, content] : disk.files) {
    names_[path] = durable_names_[path] = static_cast<int>(inodes_.size());
    inodes_.push_back({content, content, {}});
  }
}

CrashingFileSystem::~CrashingFileSystem() = default;

int64_t CrashingFileSystem::operations() const {
  absl::MutexLock lock(&mu_);
  return operations_;
}

bool CrashingFileSystem::crashed() const {
  absl::MutexLock lock(&mu_);
  return budget_ >= 0 && operations_ >= budget_;
}

absl::Status CrashingFileSystem::Operation() {
  if (budget_ >= 0 && operations_ >= budget_) return absl::UnavailableError("power cut");
  ++operations_;
  return absl::OkStatus();
}

CrashingFileSystem::Disk CrashingFileSystem::Now() const {
  absl::MutexLock lock(&mu_);
  Disk disk;
  for (const auto& [path, inode] : names_) disk.files[path] = inodes_[inode].data;
  return disk;
}

CrashingFileSystem::Disk CrashingFileSystem::AfterCrash(Crash crash, std::mt19937_64* rng) const {
  absl::MutexLock lock(&mu_);
  std::bernoulli_distribution coin(0.5);
  auto kept = [&]() {
    switch (crash) {
      case Crash::kDurableOnly:
        return false;
      case Crash::kRandom:
        return coin(*rng);
      default:
        return true;
    }
  };
  // The directory: the durable names with a subset of the changes since.
  std::map<std::string, int> names = durable_names_;
  for (const NameChange& change : name_changes_) {
    if (kept()) ApplyChange(change, &names);
  }
  Disk disk;
  for (const auto& [path, inode] : names) {
    const Inode& in = inodes_[inode];
    std::string content = in.durable;
    // The latest append that reached the disk, to tear.
    int64_t last = -1;
    std::vector<bool> applied(in.pending.size(), false);
    for (size_t i = 0; i < in.pending.size(); ++i) {
      if (!kept()) continue;
      applied[i] = true;
      if (!in.pending[i].truncate) last = static_cast<int64_t>(i);
    }
    const bool tear_last = crash == Crash::kRandom ? coin(*rng) : crash != Crash::kDurableOnly;
    const bool zeros = crash == Crash::kTornLastZeros || (crash == Crash::kRandom && coin(*rng));
    const bool latest_inode = crash == Crash::kRandom || inode == last_append_inode_;
    for (size_t i = 0; i < in.pending.size(); ++i) {
      if (!applied[i]) continue;
      const Pending& p = in.pending[i];
      if (p.truncate) {
        content.resize(p.at, '\0');
      } else if (static_cast<int64_t>(i) == last && tear_last && latest_inode &&
                 p.bytes.size() > 1) {
        const size_t half = p.bytes.size() / 2;
        Apply(&content, p.at, absl::string_view(p.bytes).substr(0, half));
        if (zeros) Apply(&content, p.at + half, std::string(p.bytes.size() - half, '\0'));
      } else {
        Apply(&content, p.at, p.bytes);
      }
    }
    disk.files[path] = std::move(content);
  }
  return disk;
}

void CrashingFileSystem::ApplyChange(const NameChange& change, std::map<std::string, int>* names) {
  switch (change.kind) {
    case NameChange::kLink:
      (*names)[change.path] = change.inode;
      break;
    case NameChange::kUnlink:
      names->erase(change.path);
      break;
    case NameChange::kRename:
      names->erase(change.from);
      (*names)[change.path] = change.inode;
      break;
  }
}

absl::Status CrashingFileSystem::AppendTo(int inode, absl::string_view data) {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Operation());
  Inode& in = inodes_[inode];
  in.pending.push_back({false, in.data.size(), std::string(data)});
  in.data.append(data.data(), data.size());
  last_append_inode_ = inode;
  return absl::OkStatus();
}

absl::Status CrashingFileSystem::SyncInode(int inode) {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Operation());
  Inode& in = inodes_[inode];
  in.durable = in.data;
  in.pending.clear();
  return absl::OkStatus();
}

absl::Status CrashingFileSystem::TruncateInode(int inode, uint64_t size) {
  Inode& in = inodes_[inode];
  in.pending.push_back({true, size, ""});
  in.data.resize(size, '\0');
  return absl::OkStatus();
}

void CrashingFileSystem::Link(const std::string& path, int inode) {
  names_[path] = inode;
  name_changes_.push_back({NameChange::kLink, path, inode});
}

void CrashingFileSystem::Unlink(const std::string& path) {
  names_.erase(path);
  name_changes_.push_back({NameChange::kUnlink, path, -1});
}

absl::StatusOr<std::unique_ptr<WritableFile>> CrashingFileSystem::OpenForAppend(
    const std::string& path, bool truncate) {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Operation());
  int inode;
  if (auto it = names_.find(path); it != names_.end()) {
    inode = it->second;
    if (truncate) RETURN_IF_ERROR(TruncateInode(inode, 0));
  } else {
    inode = static_cast<int>(inodes_.size());
    inodes_.push_back({});
    Link(path, inode);
  }
  return std::unique_ptr<WritableFile>(new File(this, inode));
}

absl::StatusOr<std::unique_ptr<ReadableFile>> CrashingFileSystem::OpenForRead(
    const std::string& path) {
  absl::MutexLock lock(&mu_);
  auto it = names_.find(path);
  if (it == names_.end()) return absl::NotFoundError(absl::StrCat("no file at ", path));
  return std::unique_ptr<ReadableFile>(new MemoryReader(inodes_[it->second].data));
}

absl::Status CrashingFileSystem::Rename(const std::string& from, const std::string& to) {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Operation());
  auto it = names_.find(from);
  if (it == names_.end()) return absl::NotFoundError(absl::StrCat("no file at ", from));
  const int inode = it->second;
  names_.erase(it);
  names_[to] = inode;
  // Atomic: the new name and the old one's removal reach the disk together or not at all.
  name_changes_.push_back({NameChange::kRename, to, inode, from});
  return absl::OkStatus();
}

absl::Status CrashingFileSystem::Remove(const std::string& path) {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Operation());
  if (names_.count(path) > 0) Unlink(path);
  return absl::OkStatus();
}

absl::Status CrashingFileSystem::Truncate(const std::string& path, uint64_t size) {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Operation());
  auto it = names_.find(path);
  if (it == names_.end()) return absl::NotFoundError(absl::StrCat("no file at ", path));
  return TruncateInode(it->second, size);
}

absl::Status CrashingFileSystem::SyncFile(const std::string& path) {
  int inode;
  {
    absl::MutexLock lock(&mu_);
    auto it = names_.find(path);
    if (it == names_.end()) return absl::NotFoundError(absl::StrCat("no file at ", path));
    inode = it->second;
  }
  return SyncInode(inode);
}

absl::Status CrashingFileSystem::SyncDir(const std::string& dir) {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Operation());
  std::vector<NameChange> left;
  for (const NameChange& change : name_changes_) {
    if (DirOf(change.path) != dir) {
      left.push_back(change);
    } else {
      ApplyChange(change, &durable_names_);
    }
  }
  name_changes_ = std::move(left);
  return absl::OkStatus();
}

absl::Status CrashingFileSystem::CreateDirs(const std::string&) { return absl::OkStatus(); }

absl::StatusOr<std::vector<std::string>> CrashingFileSystem::List(const std::string& dir) {
  absl::MutexLock lock(&mu_);
  std::vector<std::string> out;
  for (const auto& [path, inode] : names_) {
    if (DirOf(path) == dir) out.push_back(BaseName(path));
  }
  return out;
}

}  // namespace hanabi::test_support
