// One batched forward pass for the requests of all actor threads on the shared inference
// device (the batching idea of rela's batcher): each thread hands over its games' rows
// (observations and recurrent state) and waits; the batcher thread joins whatever requests
// have arrived, once every registered thread has one in or a short wait has passed, runs the
// network once, and gives each thread its slice back. New weights are swapped in between two
// forward passes, never during one.
#ifndef HANABI_SAD_ACTOR_INFERENCE_BATCHER_H_
#define HANABI_SAD_ACTOR_INFERENCE_BATCHER_H_

#include <cstdint>
#include <functional>
#include <future>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/model/model_weights.h"
#include "common/model/r2d2_net.h"

namespace hanabi::actor {

struct InferenceRequest {
  torch::Tensor obs;    // [rows, O] float32 on the CPU
  torch::Tensor legal;  // [rows, A] float32 0/1 on the CPU, for the dueling head
  R2d2Hidden hidden;    // [layers, rows, H] on the batcher's device
};

struct InferenceReply {
  torch::Tensor q;    // [rows, A] float32 on the CPU, dueled with the request's legal mask
  R2d2Hidden hidden;  // the state after this step, on the device
  int64_t weights_version = -1;
};

struct InferenceBatcherOptions {
  int clients = 1;               // the threads that will call Infer
  int64_t weights_version = -1;  // of the network given; -1 for none
  // A pass starts once every client is waiting, or this long after the first.
  absl::Duration max_wait = absl::Milliseconds(2);
  // How long (finite) Infer waits for its pass before DEADLINE_EXCEEDED. A pass takes ms (the
  // first on a GPU, seconds); this bounds the wait on a batcher thread that is stuck.
  absl::Duration reply_deadline = absl::Seconds(60);
  // Called on the batcher thread before every forward pass; empty in production. Tests throw
  // from it (a failing pass) or block in it (a stuck one).
  std::function<void()> before_pass;
};

class InferenceBatcher {
 public:
  // `net` lives on `device`; only the batcher thread runs it and changes its weights
  // (InitialHidden, on any thread, reads only its shape).
  InferenceBatcher(R2d2Net net, torch::Device device, InferenceBatcherOptions options = {});
  ~InferenceBatcher();  // Close()s and joins

  // Blocks until the pass that includes this request is done. CANCELLED after Close();
  // INTERNAL with the error's message if the pass failed (LibTorch threw); DEADLINE_EXCEEDED
  // after options.reply_deadline.
  absl::StatusOr<InferenceReply> Infer(InferenceRequest request);

  // Weights for the next pass (the newest given wins). Checked against the network before the
  // swap: FAILED_PRECONDITION (and nothing swapped) when they do not fit or hold a value that
  // is not finite (a diverged learner's: acting goes on with the weights it has).
  absl::Status SetWeights(VersionedWeights weights);
  int64_t weights_version() const;

  // The zero state for `rows` rows, on the device.
  R2d2Hidden InitialHidden(int64_t rows) const;

  // Wakes every waiter (they get CANCELLED) and stops the batcher thread.
  void Close();

  struct Stats {
    int64_t passes = 0;
    int64_t rows = 0;      // rows over all passes: rows / passes is the mean batch
    int64_t requests = 0;  // requests over all passes
    // Time inside passes (inputs to the device, the forward pass, Q back to the CPU, which
    // waits for the device): one thread runs the passes one at a time, so its change over a
    // wall-clock interval divided by the interval, the device's busy share, is at most 1.
    int64_t pass_ns = 0;
  };
  // A pass is counted before its replies are given.
  Stats stats() const;

 private:
  struct Pending {
    InferenceRequest request;
    std::promise<absl::StatusOr<InferenceReply>> reply;
  };
  void Loop();
  void RunPass(std::vector<Pending>& batch);

  R2d2Net net_;
  const torch::Device device_;
  const InferenceBatcherOptions options_;
  std::map<std::string, std::vector<int64_t>> shapes_;  // of the network's parameters
  mutable absl::Mutex mu_;
  std::vector<Pending> pending_ ABSL_GUARDED_BY(mu_);
  std::optional<VersionedWeights> new_weights_ ABSL_GUARDED_BY(mu_);
  int64_t version_ ABSL_GUARDED_BY(mu_) = -1;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  Stats stats_ ABSL_GUARDED_BY(mu_);
  std::thread thread_;
};

}  // namespace hanabi::actor

#endif  // HANABI_SAD_ACTOR_INFERENCE_BATCHER_H_
