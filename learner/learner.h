// The learner's main loop: connect to the replay server (waiting, and saying so, while it is
// unreachable), check that it serves this run's game, then train on what the TrainingPipeline
// prepares (sampled, unpacked, and priorities sent back on its own threads); every
// publish_interval updates the weights go to the LearnerService for the actors. Every eval_interval
// updates a snapshot of the weights is evaluated greedily on another thread. The status is served
// over gRPC and HTTP (/status, /metrics) and written over time to the run directory (metrics.jsonl
// and TensorBoard event files).
#ifndef HANABI_SAD_LEARNER_LEARNER_H_
#define HANABI_SAD_LEARNER_LEARNER_H_

#include <atomic>
#include <memory>
#include <optional>
#include <utility>

#include "absl/status/statusor.h"
#include "common/rpc/grpc_security.h"
#include "grpcpp/grpcpp.h"
#include "learner/learner_service.h"
#include "learner/metrics_writer.h"
#include "learner/periodic_evaluator.h"
#include "learner/status_http.h"
#include "learner/trainer.h"
#include "learner/training_pipeline.h"
#include "proto/replay_service.grpc.pb.h"
#include "proto/run_config.pb.h"

namespace hanabi::learner {

class Learner {
 public:
  // Builds the trainer, resumes from the newest checkpoint in learner.checkpoint_dir (a
  // checkpoint of another game or network is an error), and starts serving on
  // learner.listen_address (port 0 picks one; see port()) with `security`'s TLS and tokens
  // (the same for HTTP). Errors as Trainer::Create; UNAVAILABLE when the address cannot be
  // bound; FAILED_PRECONDITION / NOT_FOUND as Security::ServerCredentials.
  static absl::StatusOr<std::unique_ptr<Learner>> Create(const hanabi_sad::RunConfig& config,
                                                         Security security = Security());
  ~Learner();

  int port() const { return port_; }
  // The HTTP port (the dashboard, /status, /metrics, /history); 0 when learner.http_address is
  // empty.
  int http_port() const { return http_ == nullptr ? 0 : http_->port(); }
  const Trainer& trainer() const { return *trainer_; }

  // Where the training thread's time went during Run.
  struct Timing {
    double total_s = 0;
    double waiting_for_data_s = 0;  // blocked on the sampled-batch queue
    double unpacking_s = 0;         // unpacking batches itself (learner.unpacking in_step)
    int64_t updates = 0;
    // CPU seconds: the whole process during the training loop, and each pipeline thread over
    // its life (the sampler receives and parses batches, the unpacker makes tensors of them,
    // the updater sends priorities). The rest is the training step's (LibTorch's threads),
    // gRPC's own threads' and the evaluator's.
    double process_cpu_s = 0;
    double sampler_cpu_s = 0;
    double unpacker_cpu_s = 0;
    double updater_cpu_s = 0;
  };
  Timing timing() const { return timing_; }
  LearnerServiceImpl& service() { return *service_; }

  // Trains until `stop` is set (or learner.max_updates is reached), writes a final
  // checkpoint, then returns OK. FAILED_PRECONDITION
  // when the replay server serves another game (its config's game differs) or sends episodes that
  // do not fit; an unreachable replay server is waited for, never an error.
  absl::Status Run(const std::atomic<bool>& stop);

 private:
  Learner(const hanabi_sad::RunConfig& config, Security security)
      : config_(config), security_(std::move(security)) {}
  // The steps of Create: the gRPC service (listening), the periodic evaluator, the HTTP status.
  absl::Status StartService();
  absl::Status StartEvaluator();
  absl::Status StartHttp();
  // The training loop's clocks and latest figures.
  struct Progress {
    absl::Time started;
    double cpu_at_start = 0;  // the process's CPU seconds
    int64_t updates_at_start = 0;
    absl::Duration waiting;    // on the pipeline
    absl::Duration unpacking;  // in the pipeline's Next (in_step)
    StepStats last;
    int64_t replay_size = 0;
    double data_lag = 0;                // versions behind, of the batch trained on last
    std::optional<double> recent_rate;  // updates/s over the latest log interval
    absl::Time next_log;
    absl::Time logged_at;
    int64_t logged_updates = 0;
    absl::Duration checkpoint_every;
    absl::Time next_checkpoint;
    absl::Time next_nonfinite_warning = absl::InfinitePast();
    // The update count of the newest checkpoint written (or resumed from).
    int64_t checkpointed_updates = 0;
    // Checkpoints that failed: in all, since when they fail in a row (InfiniteFuture while the
    // latest succeeded), the back-off before the next try, and the latest error.
    int64_t checkpoints_failed = 0;
    absl::Time checkpoint_failing_since = absl::InfiniteFuture();
    absl::Duration checkpoint_backoff;
    std::string last_checkpoint_error;
  };
  // A stub for the replay server once it answers, serves this run's game and takes this
  // learner's token. CANCELLED when stopped first; FAILED_PRECONDITION otherwise.
  absl::StatusOr<std::unique_ptr<hanabi_sad::ReplayService::Stub>> ConnectToReplay(
      const std::atomic<bool>& stop);
  absl::Status Train(const std::atomic<bool>& stop, TrainingPipeline& pipeline, Progress& p);
  // One update on `next`, then what follows it: status, priorities, publishing, evaluation,
  // checkpoint, log line.
  absl::Status Step(TrainingPipeline::Prepared& next, TrainingPipeline& pipeline, Progress& p);
  // A step the trainer skipped as not finite: counted in the status, warned about at most
  // once a log interval; FAILED_PRECONDITION after learner.max_nonfinite_steps in a row.
  absl::Status SkippedStep(const StepStats& stats, TrainingPipeline& pipeline, Progress& p);
  // While no batch has come yet: the replay's size in the status, and a progress line saying
  // how far the warm-up is.
  void WarmingUp(TrainingPipeline& pipeline, Progress& p);
  hanabi_sad::LearnerStatus StatusOf(const Progress& p,
                                     const hanabi_sad::ReplayStats& replay) const;
  void LogProgress(Progress& p);
  // Writes a checkpoint when learner.checkpoint_dir is set: FAILED_PRECONDITION (and none
  // written) for weights that are not finite; the file system's error otherwise.
  absl::Status Checkpoint();
  // A checkpoint of the training loop: a failure to write it is counted, shown in the status,
  // logged and tried again after a back-off while training goes on; FAILED_PRECONDITION once
  // checkpoints have failed for learner.checkpoint_failure_timeout_s, and at once for weights
  // that are not finite.
  absl::Status PeriodicCheckpoint(Progress& p);
  // The checkpoint written when Run ends, whatever ended it, when there is training it would
  // keep: `result` unless that was OK and the checkpoint failed.
  absl::Status FinalCheckpoint(const Progress& p, absl::Status result);
  // The scalars of `status` into the run directory's metrics, when there is one.
  void WriteMetrics(const hanabi_sad::LearnerStatus& status);

  const hanabi_sad::RunConfig config_;
  Security security_;
  std::unique_ptr<Trainer> trainer_;
  std::unique_ptr<LearnerServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<StatusHttpServer> http_;
  std::unique_ptr<MetricsWriter> metrics_;
  std::unique_ptr<PeriodicEvaluator> evaluator_;
  int port_ = 0;
  Timing timing_;
};

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_LEARNER_H_
