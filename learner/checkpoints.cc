#include "learner/checkpoints.h"

#include <algorithm>
#include <filesystem>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"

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
  if (auto s = trainer->Save(tmp, fingerprint); !s.ok()) return s;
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
  if (auto s = trainer->Load(all.back().second, fingerprint); !s.ok()) return s;
  return true;
}

}  // namespace hanabi::learner
