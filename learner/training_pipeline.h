// The data path around the learner's training step, on threads it owns: the sampler streams
// batches of episodes from the replay server (reconnecting after errors), the unpacker makes
// the training step's tensors of them, and the updater sends the new priorities back without
// blocking the next step (and polls the replay's rates for the status). The training thread
// takes prepared batches with Next and gives back priorities with Update.
#ifndef HANABI_SAD_LEARNER_TRAINING_PIPELINE_H_
#define HANABI_SAD_LEARNER_TRAINING_PIPELINE_H_

#include <time.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "common/hanabi/environment.h"
#include "common/wire/run_config.h"
#include "learner/blocking_queue.h"
#include "learner/training_batch.h"
#include "proto/replay_service.grpc.pb.h"

namespace hanabi::learner {

// CPU seconds used so far by the calling thread (CLOCK_THREAD_CPUTIME_ID) or the process
// (CLOCK_PROCESS_CPUTIME_ID).
double CpuSeconds(clockid_t clock);

class TrainingPipeline {
 public:
  // Where batches are unpacked.
  //  - kAhead: on the unpacker's own thread, ahead of the step. For a step on a GPU, which
  //    leaves the CPU's cores free: the unpacking overlaps the step.
  //  - kInNext: by the training thread in Next, split across LibTorch's intra-op threads. For
  //    a step on the CPU, which already keeps every core busy: an unpacker thread beside it
  //    could only take a core from the step, and pre-empting one of LibTorch's threads stalls
  //    the others at the step's next barrier. Measured on 2 cores (learner_bench, both modes
  //    after the same ceilings), the small CPU profile loses 7.1% of its updates to the
  //    pipeline with kAhead and 3.5% with kInNext.
  enum class Unpacking { kAhead, kInNext };
  struct Prepared {
    TrainingBatch batch;
    int64_t replay_size = 0;
    double mean_weights_version = 0;  // of the policies that played the episodes
    double unpack_s = 0;              // wall seconds Next spent unpacking it (kInNext), not waiting
  };
  // CPU seconds each thread used over its life; with kInNext, unpacker_s is the process's CPU
  // time while Next unpacked (every intra-op thread's).
  struct CpuTimes {
    double sampler_s = 0;
    double unpacker_s = 0;
    double updater_s = 0;
  };

  // Starts the threads on `replay`, which must outlive the pipeline. Errors as
  // CreateEnvironment and SequenceShapeOf for the config's game.
  static absl::StatusOr<std::unique_ptr<TrainingPipeline>> Create(
      const hanabi_sad::RunConfig& config, hanabi_sad::ReplayService::Stub* replay,
      Unpacking unpacking = Unpacking::kAhead);
  ~TrainingPipeline();  // Stop()s
  TrainingPipeline(const TrainingPipeline&) = delete;
  TrainingPipeline& operator=(const TrainingPipeline&) = delete;

  // The next prepared batch, waiting at most `timeout` for data: nullopt when none is ready
  // yet (with kInNext the unpacking comes on top of the wait); the
  // unpacker's error (FAILED_PRECONDITION for episodes that do not fit the run) once it failed;
  // FAILED_PRECONDITION once the replay server refused the learner's token for sampling or for
  // priority updates (a revoked or rotated token: the sampler stops rather than retry).
  absl::StatusOr<std::optional<Prepared>> Next(absl::Duration timeout);
  // Queues the priorities of the keys of a trained batch for the replay server; never blocks:
  // when the queue is full (the replay server does not take them) they are dropped and
  // counted, and the log says so every 30 s.
  void Update(std::vector<uint64_t> keys, std::vector<double> priorities);
  // The replay server's latest stats, polled every few seconds (empty before the first).
  hanabi_sad::ReplayStats replay_stats() const;
  // Stops and joins the threads (the updater sends what is queued first, for 5 s at most: a
  // replay server that vanished does not hold the stop); their CPU times. Later calls return
  // the same.
  CpuTimes Stop();

 private:
  struct PriorityUpdate {
    std::vector<uint64_t> keys;
    std::vector<double> priorities;
  };
  TrainingPipeline(const hanabi_sad::RunConfig& config, hanabi_sad::ReplayService::Stub* replay,
                   std::unique_ptr<Environment> env, GameShape shape, Unpacking unpacking);
  void Sample();
  void Unpack();
  // One sampled batch's tensors, from `pool_`.
  absl::StatusOr<Prepared> Prepare(const hanabi_sad::SampleEpisodesResponse& response, Split split);
  // Next with kInNext.
  absl::StatusOr<std::optional<Prepared>> UnpackNext(absl::Duration timeout);
  // Records the first error, which Next then returns.
  void Failed(absl::Status error);
  // The updater thread's body: sends the priority updates queued, polls the replay's stats.
  void SendUpdates();
  // Sends one update to the replay; false when it is dropped, stopping past the drain time.
  bool SendUpdate(const PriorityUpdate& update) ABSL_LOCKS_EXCLUDED(mu_);
  void PollReplayStats();
  // Whether the sampler is cancelled; sets the stream's context to cancel it by, or clears it.
  bool SetSampleContext(grpc::ClientContext* context);
  // Records the first refusal of the learner's token, which Next then returns.
  void Refused(absl::string_view what, const grpc::Status& status);

  const hanabi_sad::RunConfig config_;
  hanabi_sad::ReplayService::Stub* const replay_;
  const std::unique_ptr<Environment> env_;  // the unpacker's
  const GameShape shape_;
  const Unpacking unpacking_;
  // The unpacker's thread's with kAhead, the training thread's with kInNext.
  TrainingBatchPool pool_;
  double next_unpack_cpu_s_ = 0;  // kInNext: the training thread's only
  BlockingQueue<hanabi_sad::SampleEpisodesResponse> sampled_{4};
  BlockingQueue<Prepared> prepared_{2};
  BlockingQueue<PriorityUpdate> updates_{16};
  mutable absl::Mutex mu_;
  grpc::ClientContext* sample_context_ ABSL_GUARDED_BY(mu_) = nullptr;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status error_ ABSL_GUARDED_BY(mu_);  // the unpacker's, or a refused token
  hanabi_sad::ReplayStats replay_stats_ ABSL_GUARDED_BY(mu_);
  CpuTimes cpu_ ABSL_GUARDED_BY(mu_);
  absl::Time drain_until_ ABSL_GUARDED_BY(mu_) = absl::InfiniteFuture();  // set by Stop
  grpc::ClientContext* update_context_ ABSL_GUARDED_BY(mu_) = nullptr;    // the call in flight
  int64_t dropped_updates_ ABSL_GUARDED_BY(mu_) = 0;
  absl::Time next_drop_warning_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  absl::Notification updater_done_;
  bool stopped_ = false;  // the caller's thread only
  std::thread sampler_;
  std::thread unpacker_;
  std::thread updater_;
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_TRAINING_PIPELINE_H_
