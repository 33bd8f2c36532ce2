#include "learner/checkpoints.h"

#include <algorithm>
#include <filesystem>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/base/status_macros.h"
#include "common/model/net_options.h"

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

}  // namespace

absl::Status WriteCheckpoint(const std::string& dir, int keep, const std::string& fingerprint,
                             Trainer* trainer) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot create ", dir, ": ", ec.message()));
  const std::string path = absl::StrCat(dir, "/checkpoint-", trainer->updates(), ".pt");
  const std::string tmp = path + ".tmp";
  RETURN_IF_ERROR(trainer->Save(tmp, fingerprint));
  std::filesystem::rename(tmp, path, ec);
  if (ec) return absl::InternalError(absl::StrCat("renaming ", tmp, ": ", ec.message()));
  auto all = List(dir);
  for (size_t i = 0; i + keep < all.size(); ++i) std::filesystem::remove(all[i].second, ec);
  return absl::OkStatus();
}

absl::StatusOr<bool> RestoreNewestCheckpoint(const std::string& dir, const std::string& fingerprint,
                                             Trainer* trainer) {
  const auto all = List(dir);
  if (all.empty()) return false;
  RETURN_IF_ERROR(trainer->Load(all.back().second, fingerprint));
  return true;
}

absl::StatusOr<CheckpointPolicy> ReadCheckpointPolicy(const std::string& path) {
  CheckpointPolicy policy;
  policy.path = path;
  if (std::filesystem::is_directory(path)) {
    const auto all = List(path);
    if (all.empty()) return absl::NotFoundError(absl::StrCat("no checkpoint-*.pt in ", path));
    policy.path = all.back().second;
  } else if (!std::filesystem::exists(path)) {
    return absl::NotFoundError(absl::StrCat("no checkpoint at ", path));
  }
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

}  // namespace hanabi::learner
