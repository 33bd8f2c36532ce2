#include "learner/metrics_writer.h"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "common/base/status_macros.h"
#include "learner/tfrecord.h"
#include "nlohmann/json.hpp"
#include "proto/tensorboard_event.pb.h"
#include "spdlog/spdlog.h"

namespace hanabi::learner {
namespace {

std::string HostName() {
  char name[256] = {};
  if (gethostname(name, sizeof(name) - 1) != 0 || name[0] == '\0') return "localhost";
  return name;
}

double UnixSeconds(absl::Time time) { return absl::ToUnixMicros(time) / 1e6; }

absl::Status WriteError(const std::string& path) {
  return absl::InternalError(absl::StrCat("writing ", path, ": ", std::strerror(errno)));
}

// Writes all of `bytes` and flushes them to the OS.
absl::Status Append(std::FILE* file, const std::string& path, const std::string& bytes) {
  if (std::fwrite(bytes.data(), 1, bytes.size(), file) != bytes.size() || std::fflush(file) != 0) {
    return WriteError(path);
  }
  return absl::OkStatus();
}

absl::Status CheckNames(const std::vector<std::pair<std::string, double>>& scalars) {
  absl::flat_hash_set<std::string> seen;
  for (const auto& [name, value] : scalars) {
    if (name.empty() || name == "time" || name == "step") {
      return absl::InvalidArgumentError(
          absl::StrCat("metric name \"", name, "\": empty, \"time\" and \"step\" are taken"));
    }
    if (!seen.insert(name).second) {
      return absl::InvalidArgumentError(absl::StrCat("metric ", name, " given twice"));
    }
  }
  return absl::OkStatus();
}

// The records an existing metrics.jsonl holds, and whether its last line lacks its newline.
struct Existing {
  std::vector<std::string> records;
  bool torn_end = false;
};

Existing ReadExisting(const std::string& path) {
  Existing existing;
  std::ifstream in(path, std::ios::binary);
  std::string line;
  int64_t skipped = 0;
  while (std::getline(in, line)) {
    existing.torn_end = in.eof();  // getline hit the end before a newline
    const nlohmann::json record = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (record.is_object() && record.contains("time") && record.contains("step")) {
      existing.records.push_back(line);
    } else {
      ++skipped;
    }
  }
  if (skipped > 0) {
    spdlog::warn("metrics: skipped {} line(s) of {} that are not metrics records", skipped, path);
  }
  return existing;
}

}  // namespace

MetricsWriter::MetricsWriter(std::string jsonl_path, File jsonl, std::string event_path,
                             File events, std::vector<std::string> history)
    : jsonl_path_(std::move(jsonl_path)),
      event_path_(std::move(event_path)),
      jsonl_(std::move(jsonl)),
      events_(std::move(events)),
      history_(std::move(history)) {}

absl::StatusOr<std::unique_ptr<MetricsWriter>> MetricsWriter::Create(const std::string& run_dir) {
  if (run_dir.empty()) return absl::InvalidArgumentError("metrics run dir is empty");
  std::error_code ec;
  std::filesystem::create_directories(run_dir, ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot create ", run_dir, ": ", ec.message()));

  const std::filesystem::path dir(run_dir);
  const std::string jsonl_path = (dir / "metrics.jsonl").string();
  Existing existing = ReadExisting(jsonl_path);
  File jsonl(std::fopen(jsonl_path.c_str(), "ab"));
  if (jsonl == nullptr) {
    return absl::InternalError(
        absl::StrCat("cannot open ", jsonl_path, ": ", std::strerror(errno)));
  }
  // A line torn by a crash gets its newline, so the next record starts a line of its own.
  if (existing.torn_end) {
    RETURN_IF_ERROR(Append(jsonl.get(), jsonl_path, "\n"));
  }

  // A new event file per writer: "x" opens only a file that does not exist yet, so a second
  // writer in the same second gets the next suffix instead of writing into the first's file.
  const absl::Time now = absl::Now();
  const std::string base =
      (dir / absl::StrCat("events.out.tfevents.", absl::ToUnixSeconds(now), ".", HostName()))
          .string();
  std::string event_path = base;
  File events(std::fopen(event_path.c_str(), "wbx"));
  for (int suffix = 1; events == nullptr && errno == EEXIST; ++suffix) {
    event_path = absl::StrCat(base, ".", suffix);
    events.reset(std::fopen(event_path.c_str(), "wbx"));
  }
  if (events == nullptr) {
    return absl::InternalError(
        absl::StrCat("cannot create ", event_path, ": ", std::strerror(errno)));
  }
  tensorboard::Event header;
  header.set_wall_time(UnixSeconds(now));
  header.set_file_version("brain.Event:2");
  if (absl::Status s = Append(events.get(), event_path, TfRecord(header.SerializeAsString()));
      !s.ok()) {
    return s;
  }
  spdlog::info("metrics to {} and {}", jsonl_path, event_path);
  return std::unique_ptr<MetricsWriter>(new MetricsWriter(
      jsonl_path, std::move(jsonl), event_path, std::move(events), std::move(existing.records)));
}

absl::Status MetricsWriter::Write(int64_t step,
                                  const std::vector<std::pair<std::string, double>>& scalars) {
  RETURN_IF_ERROR(CheckNames(scalars));
  const double wall_time = UnixSeconds(absl::Now());

  nlohmann::ordered_json line;
  line["time"] = wall_time;
  line["step"] = step;
  tensorboard::Event event;
  event.set_wall_time(wall_time);
  event.set_step(step);
  tensorboard::Summary* summary = event.mutable_summary();
  for (const auto& [name, value] : scalars) {
    line[name] = value;
    tensorboard::Summary::Value* v = summary->add_value();
    v->set_tag(name);
    v->set_simple_value(static_cast<float>(value));
  }
  std::string text;
  try {
    text = line.dump();
  } catch (const nlohmann::json::exception& e) {  // a name that is not UTF-8
    return absl::InvalidArgumentError(absl::StrCat("metrics at step ", step, ": ", e.what()));
  }
  const std::string record = TfRecord(event.SerializeAsString());

  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(Append(jsonl_.get(), jsonl_path_, text + "\n"));
  history_.push_back(std::move(text));
  return Append(events_.get(), event_path_, record);
}

std::string MetricsWriter::HistoryJson(int64_t from) const {
  absl::MutexLock lock(&mu_);
  const int64_t size = static_cast<int64_t>(history_.size());
  std::string json = absl::StrCat("{\"from\": ", from, ", \"next\": ", size, ", \"records\": [");
  for (int64_t i = from; i < size; ++i) {
    if (i > from) json += ",\n";
    json += history_[i];
  }
  json += "]}\n";
  return json;
}

}  // namespace hanabi::learner
