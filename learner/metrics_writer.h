// A run's scalar metrics on disk, in two forms written together:
//   RUN_DIR/metrics.jsonl: one JSON object a line, {"time": unix seconds, "step": N, name: value,
//     ...}, for scripts; a reopened run dir appends to it.
//   RUN_DIR/events.out.tfevents.<unix time>.<hostname>: a TensorBoard event file (TFRecords of
//     tensorboard.Event, proto/tensorboard_event.proto), so `tensorboard --logdir RUN_DIR` plots
//     them; every Create starts a new one (".1", ".2", ... added if that name is taken).
// Each Write is flushed to the OS before it returns, so a crash of the process loses nothing
// written. The writer also keeps every metrics.jsonl record in memory, those of earlier runs in
// the same run dir included, for the dashboard's history (about 60 KB per hour at the default
// intervals). Thread-safe.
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
  // Creates `run_dir` (and its parents) when missing, reads the records metrics.jsonl already
  // holds (a line that is not a JSON object with "time" and "step", such as one torn by a crash,
  // is skipped with a warning), opens it for appending (after a newline when a torn line ends
  // it) and starts a new event file. Errors: INVALID_ARGUMENT for an empty run_dir; INTERNAL,
  // naming the path, when the directory or a file cannot be created.
  static absl::StatusOr<std::unique_ptr<MetricsWriter>> Create(const std::string& run_dir);

  MetricsWriter(const MetricsWriter&) = delete;
  MetricsWriter& operator=(const MetricsWriter&) = delete;

  // Appends the scalars at `step` to both files, stamped with the current time. TensorBoard
  // stores each value as a float; JSON has no NaN or infinity, so those are null there.
  // Errors: INVALID_ARGUMENT (nothing written) for an empty, duplicated or non-UTF-8 name or
  // one named "time" or "step"; INTERNAL, naming the file, when writing fails.
  absl::Status Write(int64_t step, const std::vector<std::pair<std::string, double>>& scalars);

  // The records from index `from` on (0: the first of the file), as JSON:
  //   {"from": from, "next": index after the last, "records": [metrics.jsonl objects]}
  // A `from` past the end gives no records (and "next" the count).
  std::string HistoryJson(int64_t from) const;

  const std::string& jsonl_path() const { return jsonl_path_; }
  const std::string& event_path() const { return event_path_; }

 private:
  struct FileCloser {
    void operator()(std::FILE* file) const { std::fclose(file); }
  };
  using File = std::unique_ptr<std::FILE, FileCloser>;

  MetricsWriter(std::string jsonl_path, File jsonl, std::string event_path, File events,
                std::vector<std::string> history);

  const std::string jsonl_path_;
  const std::string event_path_;
  mutable absl::Mutex mu_;
  File jsonl_ ABSL_GUARDED_BY(mu_);
  File events_ ABSL_GUARDED_BY(mu_);
  // Every record, each a JSON object's text as in metrics.jsonl (without the newline).
  std::vector<std::string> history_ ABSL_GUARDED_BY(mu_);
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_METRICS_WRITER_H_
