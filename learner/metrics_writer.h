// A run's scalar metrics on disk, in two forms written together:
//   RUN_DIR/metrics.jsonl: one JSON object a line, {"time": unix seconds, "step": N, name: value,
//     ...}, for scripts; a reopened run dir appends to it.
//   RUN_DIR/events.out.tfevents.<unix time>.<hostname>: a TensorBoard event file (TFRecords of
//     tensorboard.Event, proto/tensorboard_event.proto), so `tensorboard --logdir RUN_DIR` plots
//     them; every Create starts a new one (".1", ".2", ... added if that name is taken).
// Each Write is flushed to the OS before it returns, so a crash of the process loses nothing
// written. Thread-safe.
#ifndef HANABI_SAD_LEARNER_METRICS_WRITER_H_
#define HANABI_SAD_LEARNER_METRICS_WRITER_H_

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace hanabi::learner {

class MetricsWriter {
 public:
  // Creates `run_dir` (and its parents) when missing, opens metrics.jsonl for appending and
  // starts a new event file. Errors: INVALID_ARGUMENT for an empty run_dir; INTERNAL, naming the
  // path, when the directory or a file cannot be created.
  static absl::StatusOr<std::unique_ptr<MetricsWriter>> Create(const std::string& run_dir);

  MetricsWriter(const MetricsWriter&) = delete;
  MetricsWriter& operator=(const MetricsWriter&) = delete;

  // Appends the scalars at `step` to both files, stamped with the current time. TensorBoard
  // stores each value as a float; JSON has no NaN or infinity, so those are null there.
  // Errors: INVALID_ARGUMENT (nothing written) for an empty, duplicated or non-UTF-8 name or
  // one named "time" or "step"; INTERNAL, naming the file, when writing fails.
  absl::Status Write(int64_t step, const std::vector<std::pair<std::string, double>>& scalars);

  const std::string& jsonl_path() const { return jsonl_path_; }
  const std::string& event_path() const { return event_path_; }

 private:
  struct FileCloser {
    void operator()(std::FILE* file) const { std::fclose(file); }
  };
  using File = std::unique_ptr<std::FILE, FileCloser>;

  MetricsWriter(std::string jsonl_path, File jsonl, std::string event_path, File events);

  const std::string jsonl_path_;
  const std::string event_path_;
  absl::Mutex mu_;
  File jsonl_ ABSL_GUARDED_BY(mu_);
  File events_ ABSL_GUARDED_BY(mu_);
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_METRICS_WRITER_H_
