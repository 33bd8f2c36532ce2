#include "learner/checkpoints.h"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/base/status_macros.h"
#include "common/files/byte_io.h"
#include "common/files/checksummed_file.h"
#include "common/model/net_options.h"
#include "common/model/torch_error.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

constexpr char kMagic[8] = {'H', 'S', 'A', 'D', 'C', 'K', 'P', '1'};
constexpr size_t kTrailerBytes = sizeof(kMagic) + sizeof(uint32_t);

// (updates, path) of every checkpoint in `dir`, oldest first.
absl::StatusOr<std::vector<std::pair<int64_t, std::string>>> List(const std::string& dir,
                                                                  FileSystem* fs) {
  std::vector<std::pair<int64_t, std::string>> out;
  ASSIGN_OR_RETURN(const std::vector<std::string> names, fs->List(dir));
  for (const std::string& filename : names) {
    absl::string_view name = filename;
    int64_t updates = 0;
    if (absl::ConsumePrefix(&name, "checkpoint-") && absl::ConsumeSuffix(&name, ".pt") &&
        absl::SimpleAtoi(name, &updates)) {
      out.emplace_back(updates, absl::StrCat(dir, "/", filename));
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

absl::Status WriteCheckpointFile(const std::string& path, const std::string& archive,
                                 FileSystem* fs) {
  ASSIGN_OR_RETURN(auto file, ChecksummedFileWriter::Create(path, fs));
  RETURN_IF_ERROR(file->Append(archive));
  RETURN_IF_ERROR(file->Append(absl::string_view(kMagic, sizeof(kMagic))));
  return file->Commit();  // the CRC of both, fsync, rename, directory fsync
}

absl::StatusOr<std::string> ReadCheckpointFile(const std::string& path, FileSystem* fs) {
  ASSIGN_OR_RETURN(auto file, fs->OpenForRead(path));
  std::string bytes(file->size(), '\0');
  ASSIGN_OR_RETURN(const size_t got, file->Read(bytes.data(), bytes.size()));
  if (got != bytes.size()) {
    return absl::DataLossError(absl::StrCat("checkpoint ", path, " shrank while it was read"));
  }
  if (bytes.size() < kTrailerBytes ||
      std::memcmp(bytes.data() + bytes.size() - kTrailerBytes, kMagic, sizeof(kMagic)) != 0) {
    return bytes;  // the version before the checksum: LibTorch's archive alone
  }
  uint32_t stored;
  std::memcpy(&stored, bytes.data() + bytes.size() - sizeof(stored), sizeof(stored));
  if (!ChecksumMatches(stored,
                       Crc32(absl::string_view(bytes.data(), bytes.size() - sizeof(stored))))) {
    return absl::DataLossError(absl::StrCat(
        "checkpoint ", path, " is damaged: its checksum does not match (a changed bit, or a copy "
        "cut short)"));
  }
  bytes.resize(bytes.size() - kTrailerBytes);
  return bytes;
}

absl::Status WriteCheckpoint(const std::string& dir, int keep, const std::string& fingerprint,
                             Trainer* trainer, FileSystem* fs) {
  RETURN_IF_ERROR(fs->CreateDirs(dir));
  const std::string path = absl::StrCat(dir, "/checkpoint-", trainer->updates(), ".pt");
  ASSIGN_OR_RETURN(const std::string archive, trainer->Serialize(fingerprint));
  // Durable before it counts: the file's data, then its name. Only then may older checkpoints
  // go, so a crash at any point leaves at least one whole checkpoint.
  RETURN_IF_ERROR(WriteCheckpointFile(path, archive, fs));
  ASSIGN_OR_RETURN(const auto all, List(dir, fs));
  bool removed = false;
  for (size_t i = 0; i + keep < all.size(); ++i) {
    RETURN_IF_ERROR(fs->Remove(all[i].second));
    removed = true;
  }
  if (removed) RETURN_IF_ERROR(fs->SyncDir(dir));
  return absl::OkStatus();
}

absl::StatusOr<bool> RestoreNewestCheckpoint(const std::string& dir, const std::string& fingerprint,
                                             Trainer* trainer, FileSystem* fs) {
  ASSIGN_OR_RETURN(const auto all, List(dir, fs));
  if (all.empty()) return false;
  // The newest that can be read: a newest one damaged (a disk's fault, a copy cut short) falls
  // back to the one before it, which is why it is kept until the next is durable. A checkpoint
  // of another run (FAILED_PRECONDITION) is no damage, and stays an error.
  absl::Status newest;
  for (auto it = all.rbegin(); it != all.rend(); ++it) {
    absl::StatusOr<std::string> archive = ReadCheckpointFile(it->second, fs);
    absl::Status loaded = archive.status();
    if (loaded.ok()) loaded = trainer->Restore(*archive, it->second, fingerprint);
    if (loaded.ok()) {
      if (!newest.ok()) {
        spdlog::warn("resuming from the previous checkpoint {}: the newer one is unreadable ({})",
                     it->second, std::string(newest.message()));
      }
      return true;
    }
    if (!absl::IsDataLoss(loaded)) return loaded;
    if (newest.ok()) newest = loaded;
  }
  return newest;
}

namespace {

// The policy in one checkpoint file. DATA_LOSS when it cannot be read.
absl::StatusOr<CheckpointPolicy> ReadPolicyFile(const std::string& path) {
  CheckpointPolicy policy;
  policy.path = path;
  ASSIGN_OR_RETURN(const std::string bytes, ReadCheckpointFile(path));
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(bytes.data(), bytes.size(), torch::kCPU);
    c10::IValue config, updates;
    archive.read("config", config);
    archive.read("updates", updates);
    if (!config.isString() || !policy.config.ParseFromString(config.toStringRef())) {
      return absl::DataLossError(absl::StrCat(policy.path, ": the run config does not parse"));
    }
    policy.updates = updates.toInt();
    ASSIGN_OR_RETURN(auto options, NetOptionsFor(policy.config));
    policy.net = R2d2Net(options);
    torch::serialize::InputArchive online;
    archive.read("online", online);
    policy.net->load(online);
    policy.net->eval();
  } catch (const std::exception& e) {
    return absl::DataLossError(
        absl::StrCat("checkpoint ", policy.path, " cannot be read: ", TorchErrorMessage(e)));
  }
  return policy;
}

}  // namespace

absl::StatusOr<CheckpointPolicy> ReadCheckpointPolicy(const std::string& path) {
  if (!std::filesystem::is_directory(path)) {
    if (!std::filesystem::exists(path)) {
      return absl::NotFoundError(absl::StrCat("no checkpoint at ", path));
    }
    return ReadPolicyFile(path);
  }
  ASSIGN_OR_RETURN(const auto all, List(path, FileSystem::Posix()));
  if (all.empty()) return absl::NotFoundError(absl::StrCat("no checkpoint-*.pt in ", path));
  // The newest readable, as the learner resumes.
  absl::Status newest;
  for (auto it = all.rbegin(); it != all.rend(); ++it) {
    auto policy = ReadPolicyFile(it->second);
    if (policy.ok()) {
      if (!newest.ok()) {
        spdlog::warn("reading the previous checkpoint {}: the newer one is unreadable ({})",
                     it->second, std::string(newest.message()));
      }
      return policy;
    }
    if (!absl::IsDataLoss(policy.status())) return policy.status();
    if (newest.ok()) newest = policy.status();
  }
  return newest;
}

}  // namespace hanabi::learner
