#include "learner/checkpoints.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/base/status_macros.h"
#include "common/model/net_options.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

// (updates, path) of every checkpoint in `dir`, oldest first.
std::vector<std::pair<int64_t, std::string>> List(const std::string& dir) {
  std::vector<std::pair<int64_t, std::string>> out;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string filename = entry.path().filename().string();
    absl::string_view name = filename;
    int64_t updates = 0;
    if (absl::ConsumePrefix(&name, "checkpoint-") && absl::ConsumeSuffix(&name, ".pt") &&
        absl::SimpleAtoi(name, &updates)) {
      out.emplace_back(updates, entry.path().string());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// fsync of a file (`directory`: of a directory's entries). INTERNAL naming it when it fails.
absl::Status Fsync(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | (directory ? O_DIRECTORY : 0));
  if (fd < 0) return absl::InternalError(absl::StrCat("cannot open ", path, ": ", strerror(errno)));
  const int synced = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  if (synced != 0)
    return absl::InternalError(absl::StrCat("fsync of ", path, ": ", strerror(error)));
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteCheckpoint(const std::string& dir, int keep, const std::string& fingerprint,
                             Trainer* trainer) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot create ", dir, ": ", ec.message()));
  const std::string path = absl::StrCat(dir, "/checkpoint-", trainer->updates(), ".pt");
  const std::string tmp = path + ".tmp";
  RETURN_IF_ERROR(trainer->Save(tmp, fingerprint));
  // Durable before it counts: the file's data, then its name. Only then may older checkpoints
  // go, so a crash at any point leaves at least one whole checkpoint.
  if (absl::Status s = Fsync(tmp, /*directory=*/false); !s.ok()) {
    std::filesystem::remove(tmp, ec);
    return s;
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) return absl::InternalError(absl::StrCat("renaming ", tmp, ": ", ec.message()));
  RETURN_IF_ERROR(Fsync(dir, /*directory=*/true));
  auto all = List(dir);
  for (size_t i = 0; i + keep < all.size(); ++i) std::filesystem::remove(all[i].second, ec);
  return absl::OkStatus();
}

absl::StatusOr<bool> RestoreNewestCheckpoint(const std::string& dir, const std::string& fingerprint,
                                             Trainer* trainer) {
  const auto all = List(dir);
  if (all.empty()) return false;
  // The newest that can be read: a newest one damaged (a disk's fault, a copy cut short) falls
  // back to the one before it, which is why it is kept until the next is durable. A checkpoint
  // of another run (FAILED_PRECONDITION) is no damage, and stays an error.
  absl::Status newest;
  for (auto it = all.rbegin(); it != all.rend(); ++it) {
    const absl::Status loaded = trainer->Load(it->second, fingerprint);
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
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(policy.path, torch::kCPU);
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
  } catch (const c10::Error& e) {
    return absl::DataLossError(
        absl::StrCat("checkpoint ", policy.path, " cannot be read: ", e.what_without_backtrace()));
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
  const auto all = List(path);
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
