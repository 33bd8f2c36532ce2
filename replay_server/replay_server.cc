#include "replay_server/replay_server.h"

#include <malloc.h>

#include <filesystem>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"
#include "common/wire/episode_validator.h"
#include "spdlog/spdlog.h"

namespace hanabi::replay {
namespace {

// How often freed memory goes back to the system (malloc_trim). Every insert frees request
// buffers and an evicted episode, and glibc keeps what was freed between long-lived episodes:
// without trimming, resident memory rose to about 8 times the content (replay_bench, capacity
// 4,096, 300,000 inserts: 89 KB per stored episode, levelling off; trimmed every second: 17 KB).
// A trim takes milliseconds.
constexpr absl::Duration kTrimInterval = absl::Seconds(1);

}  // namespace

std::string ReplayServer::Fingerprint(const hanabi_sad::RunConfig& config) {
  // The game by meaning, and the unit stored: whole episodes, or IQL's seat sequences.
  const auto shape = SequenceShapeOf(config);
  return absl::StrCat(GameIdentity(config.game()), "; entries of ",
                      shape.ok() ? shape->seats_per_sequence : 0, " seats");
}

ReplayBufferOptions ReplayServer::BufferOptions(const hanabi_sad::RunConfig& config) {
  ReplayBufferOptions options;
  options.capacity = config.replay().capacity();
  options.alpha = config.replay().alpha();
  options.min_size_to_sample = config.replay().min_size_to_sample();
  options.samples_per_insert = config.replay().samples_per_insert();
  options.samples_per_insert_tolerance = config.replay().samples_per_insert_tolerance();
  options.max_bytes = config.replay().max_bytes();
  return options;
}

ReplayServer::ReplayServer(const hanabi_sad::RunConfig& config, Security security)
    : config_(config),
      security_(std::move(security)),
      buffer_(std::make_unique<ReplayBuffer>(BufferOptions(config))) {}

absl::StatusOr<ReplayStoreOptions> ReplayServer::StoreOptions(const hanabi_sad::RunConfig& config,
                                                              bool read_only) {
  ASSIGN_OR_RETURN(const GameShape shape, SequenceShapeOf(config));
  ReplayStoreOptions options;
  options.path = config.replay().checkpoint_path();
  options.fingerprint = Fingerprint(config);
  options.shape = shape;
  options.wal_sync_interval_ms = config.replay().wal_sync_interval_ms();
  options.log_segment_bytes = config.replay().log_segment_bytes();
  options.read_only = read_only;
  return options;
}

absl::Status ReplayServer::Restore(ReplayStore& store, ReplayBuffer* buffer,
                                   const std::string& path) {
  ASSIGN_OR_RETURN(const ReplayStore::Restored restored, store.Restore(buffer));
  if (restored.from_checkpoint > 0) {
    spdlog::info("restored {} episodes from {}", restored.from_checkpoint, path);
  } else {
    spdlog::info("no checkpoint at {} yet{}", path,
                 restored.log.records > 0 ? "" : "; starting empty");
  }
  if (restored.log.torn_bytes > 0) {
    spdlog::warn(
        "write-ahead log {}.wal: dropped a torn tail of {} bytes (writes a crash cut off, never "
        "acknowledged){}",
        path, restored.log.torn_bytes,
        restored.log.torn_moved_to.empty()
            ? ""
            : absl::StrCat("; its bytes are kept in ", restored.log.torn_moved_to));
  }
  if (restored.log.segments > 0) {
    spdlog::info(
        "write-ahead log {}.wal: {} records in {} segments, {} episodes restored over the "
        "checkpoint",
        path, restored.log.records, restored.log.segments, restored.from_log);
  }
  return absl::OkStatus();
}

absl::Status ReplayServer::List(const hanabi_sad::RunConfig& config, ReplayBuffer* buffer) {
  if (config.replay().checkpoint_path().empty()) return absl::OkStatus();
  ASSIGN_OR_RETURN(const ReplayStoreOptions options, StoreOptions(config, /*read_only=*/true));
  ASSIGN_OR_RETURN(auto store, ReplayStore::Open(options));
  return Restore(*store, buffer, options.path);
}

absl::Status ReplayServer::failure() {
  const absl::Status s = store_ == nullptr ? absl::OkStatus() : store_->broken();
  // A store that takes nothing more must not pass its health checks: its supervisor (compose,
  // Kubernetes) restarts it, and the restart reads back what is on disk.
  if (!s.ok() && server_ != nullptr) {
    server_->GetHealthCheckService()->SetServingStatus(false);
  }
  return s;
}

absl::StatusOr<std::unique_ptr<ReplayServer>> ReplayServer::Create(
    const hanabi_sad::RunConfig& config, Security security) {
  RETURN_IF_ERROR(ValidateRunConfig(config));
  ASSIGN_OR_RETURN(auto shape, SequenceShapeOf(config));
  std::unique_ptr<ReplayServer> server(new ReplayServer(config, std::move(security)));
  ASSIGN_OR_RETURN(auto credentials,
                   server->security_.ServerCredentials(
                       "replay.listen_address", config.replay().listen_address(),
                       {Role::kActor, Role::kLearner, Role::kViewer}, ReplayServiceImpl::Roles()));

  if (config.replay().max_bytes() > 0 && config.replay().max_bytes() < MaxEpisodeBytes(shape)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "replay.max_bytes ", config.replay().max_bytes(),
        " is below the largest episode of the run's game (", MaxEpisodeBytes(shape), " bytes)"));
  }
  if (!config.replay().checkpoint_path().empty()) {
    ASSIGN_OR_RETURN(const ReplayStoreOptions options, StoreOptions(config, /*read_only=*/false));
    ASSIGN_OR_RETURN(server->store_, ReplayStore::Open(options));
    RETURN_IF_ERROR(Restore(*server->store_, server->buffer_.get(), options.path));
  }
  server->service_ = std::make_unique<ReplayServiceImpl>(config, shape, server->buffer_.get(),
                                                         &server->security_, server->store_.get());

  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.replay().listen_address(), credentials, &server->port_);
  builder.SetMaxReceiveMessageSize(config.replay().max_message_bytes());
  builder.SetMaxSendMessageSize(config.replay().max_message_bytes());
  SetServerKeepalive(builder);
  builder.RegisterService(server->service_.get());
  server->server_ = builder.BuildAndStart();
  if (server->server_ == nullptr || server->port_ == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on ", config.replay().listen_address()));
  }
  spdlog::info("replay server listening on port {} ({}; capacity {}, alpha {}, min size {})",
               server->port_, server->security_.enabled() ? "TLS and tokens" : "no TLS",
               config.replay().capacity(), config.replay().alpha(),
               config.replay().min_size_to_sample());
  server->background_ = std::thread([s = server.get()] { s->BackgroundLoop(); });
  return server;
}

std::shared_ptr<grpc::Channel> ReplayServer::InProcessChannel() const {
  return server_->InProcessChannel(ClientChannelArguments(config_.replay().max_message_bytes()));
}

ReplayServer::~ReplayServer() {
  if (auto s = Shutdown(); !s.ok())
    spdlog::error("replay server shutdown: {}", std::string(s.message()));
}

absl::Status ReplayServer::Checkpoint() {
  if (store_ == nullptr) return absl::OkStatus();
  const absl::Time start = absl::Now();
  RETURN_IF_ERROR(store_->Checkpoint(*buffer_));
  spdlog::info("checkpoint: {} episodes to {} in {:.2f} s", buffer_->size(),
               config_.replay().checkpoint_path(), absl::ToDoubleSeconds(absl::Now() - start));
  return absl::OkStatus();
}

void ReplayServer::BackgroundLoop() {
  const absl::Duration stats_every = absl::Seconds(config_.replay().stats_log_interval_s());
  const absl::Duration checkpoint_every = absl::Seconds(config_.replay().checkpoint_interval_s());
  absl::Time next_stats = absl::Now() + stats_every;
  absl::Time next_checkpoint = absl::Now() + checkpoint_every;
  // With an fsync interval the log is also flushed when inserts stop.
  const absl::Duration sync_every =
      store_ != nullptr && store_->logging() && config_.replay().wal_sync_interval_ms() > 0
          ? absl::Milliseconds(config_.replay().wal_sync_interval_ms())
          : absl::InfiniteDuration();
  absl::Time next_sync = absl::Now() + sync_every;
  absl::Time next_trim = absl::Now() + kTrimInterval;
  absl::Duration checkpoint_backoff;
  absl::MutexLock lock(&mu_);
  while (true) {
    const absl::Time wake = std::min({next_stats, next_checkpoint, next_sync, next_trim});
    mu_.AwaitWithDeadline(absl::Condition(&stopping_), wake);
    if (stopping_) return;
    mu_.Unlock();
    const absl::Time now = absl::Now();
    if (now >= next_stats) {
      const hanabi_sad::ReplayStats s = service_->Stats();
      std::vector<std::string> rejected;
      for (const auto& [reason, count] : s.rejected())
        rejected.push_back(absl::StrCat(reason, "=", count));
      spdlog::info(
          "replay: size {}/{} inserted {} sampled {} evicted {} duplicates {} rejected [{}] "
          "insert {:.1f}/s sample {:.1f}/s held {:.1f} MB samples/insert {:.2f} waited on the "
          "limiter: inserts {:.1f} s samples {:.1f} s streams: insert {} sample {} log {:.1f} MB "
          "in {} segments{}",
          s.size(), s.capacity(), s.inserted(), s.sampled(), s.evicted(), s.duplicates(),
          absl::StrJoin(rejected, " "), s.insert_rate(), s.sample_rate(), s.bytes_held() / 1e6,
          s.samples_per_insert(), s.insert_wait_s(), s.sample_wait_s(), s.insert_streams(),
          s.sample_streams(), s.log_bytes() / 1e6, s.log_segments(),
          s.checkpoint_failures_in_a_row() > 0
              ? absl::StrCat(" checkpoints failing: ", s.checkpoint_failures_in_a_row(),
                             " in a row")
              : "");
      next_stats = now + stats_every;
    }
    if (now >= next_trim) {
      malloc_trim(0);
      next_trim = now + kTrimInterval;
    }
    if (now >= next_sync) {
      if (auto st = store_->Sync(); !st.ok()) spdlog::error("{}", std::string(st.message()));
      next_sync = now + sync_every;
    }
    if (now >= next_checkpoint) {
      // A failed checkpoint loses nothing (the log keeps everything until one succeeds): it is
      // tried again after 10 s, doubling up to the interval, and its failures are in the stats.
      if (auto st = Checkpoint(); !st.ok()) {
        checkpoint_backoff = checkpoint_backoff == absl::ZeroDuration()
                                 ? std::min(absl::Seconds(10), checkpoint_every)
                                 : std::min(checkpoint_backoff * 2, checkpoint_every);
        spdlog::error("checkpoint failed ({}); the write-ahead log keeps everything, next try in {}",
                      std::string(st.message()), absl::FormatDuration(checkpoint_backoff));
        next_checkpoint = absl::Now() + checkpoint_backoff;
      } else {
        checkpoint_backoff = absl::ZeroDuration();
        next_checkpoint = absl::Now() + checkpoint_every;
      }
    }
    mu_.Lock();
  }
}

absl::Status ReplayServer::Shutdown() {
  if (stopped_) return absl::OkStatus();
  stopped_ = true;
  // A server that never started serving (Create failed: a corrupt checkpoint or log, an
  // address in use) has nothing new, and must not overwrite what it could not read.
  if (server_ == nullptr) return absl::OkStatus();
  spdlog::info("replay server stopping");
  service_->BeginShutdown();
  buffer_->Close();
  // Refuses new calls at once; in-flight ones get a moment, then are cancelled.
  if (server_ != nullptr)
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  {
    absl::MutexLock lock(&mu_);
    stopping_ = true;
  }
  if (background_.joinable()) background_.join();
  const absl::Status s = Checkpoint();
  spdlog::info("replay server stopped");
  return s;
}

}  // namespace hanabi::replay
