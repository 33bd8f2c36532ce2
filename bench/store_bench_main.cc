// store_bench: the replay's store against LMDB, the measurement behind keeping the store (see
// docs/benchmarks.md's replay figures). Built only where Debian's liblmdb-dev is installed (it is
// not a dependency of the project).
//
// Both stores take the same episodes (2-player Hanabi, as replay_bench's) in the same requests
// (--request_episodes, the actor's 256), each request made durable before the next (the replay
// fsyncs before acknowledging): the replay's ReplayStore (the log appended and fsynced) and an
// LMDB environment (one write transaction per request, committed with LMDB's default fsync).
// Then each restarts: the replay's store writes its checkpoint and is restored from it into a
// buffer, every episode validated; LMDB's environment is opened again and every record is read,
// parsed and validated into a buffer the same way. Prints JSON.
#include <lmdb.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/hanabi/hanabi_env.h"
#include "common/wire/episode_validator.h"
#include "common/wire/run_config.h"
#include "replay_server/replay_server.h"
#include "replay_server/storage/replay_store.h"
#include "spdlog/spdlog.h"
#include "tests/episode_fixtures.h"

ABSL_FLAG(int, episodes, 1 << 17, "Episodes stored (and restored) by each store.");
ABSL_FLAG(int, request_episodes, 256, "Episodes per durable request.");
ABSL_FLAG(std::string, dir, "", "Where the stores' files go (default: a temporary directory).");

namespace {

using hanabi::replay::ReplayBuffer;
using hanabi::replay::ReplayServer;
using hanabi::replay::StoredEpisode;

void Check(int rc, const char* what) {
  if (rc != 0) {
    std::fprintf(stderr, "store_bench: %s: %s\n", what, mdb_strerror(rc));
    std::exit(1);
  }
}

void Check(const absl::Status& s, const char* what) {
  if (!s.ok()) {
    std::fprintf(stderr, "store_bench: %s: %s\n", what, std::string(s.message()).c_str());
    std::exit(1);
  }
}

// The episodes both stores hold: 512 recorded games, each stored under its own sequence.
class EpisodeSource {
 public:
  EpisodeSource() {
    hanabi::HanabiEnvOptions env_options;
    env_options.params.players = 2;
    env_options.params.seed = 1;
    auto env = *hanabi::HanabiEnv::Create(env_options);
    std::mt19937_64 rng(7);
    for (int i = 0; i < 512; ++i) {
      pool_.push_back(hanabi::test_support::RecordLongEpisode(env.get(), &rng, "bench", i));
    }
  }
  std::shared_ptr<const StoredEpisode> operator()(int i) const {
    hanabi_sad::Episode e = pool_[i % pool_.size()];
    e.set_sequence(i);
    return StoredEpisode::Compact(std::move(e));
  }

 private:
  std::vector<hanabi_sad::Episode> pool_;
};

struct StoreFigures {
  double insert_per_s = 0, checkpoint_s = 0, restart_s = 0;
  int64_t bytes_on_disk = 0;
};

int64_t BytesIn(const std::string& dir) {
  int64_t bytes = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    bytes += static_cast<int64_t>(e.file_size());
  }
  return bytes;
}

// The replay's store: `n` durable inserts (synced every `per_request`), its checkpoint, and a
// restart that restores them all.
StoreFigures MeasureReplayStore(const hanabi_sad::RunConfig& config, const EpisodeSource& episode,
                                int n, int per_request) {
  StoreFigures f;
  {
    auto options = *ReplayServer::StoreOptions(config, /*read_only=*/false);
    auto store = *hanabi::replay::ReplayStore::Open(options);
    ReplayBuffer buffer(ReplayServer::BufferOptions(config));
    Check(store->Restore(&buffer).status(), "restore");
    const absl::Time start = absl::Now();
    for (int i = 0; i < n; ++i) {
      auto stored = episode(i);
      auto outcome = *buffer.Insert(stored);
      Check(store->Log(outcome.key, stored->rest.initial_priority(), *stored), "log");
      if ((i + 1) % per_request == 0 || i + 1 == n) Check(store->Sync(), "sync");
    }
    f.insert_per_s = n / absl::ToDoubleSeconds(absl::Now() - start);
    const absl::Time checkpoint = absl::Now();
    Check(store->Checkpoint(buffer), "checkpoint");
    f.checkpoint_s = absl::ToDoubleSeconds(absl::Now() - checkpoint);
  }
  const absl::Time start = absl::Now();
  auto options = *ReplayServer::StoreOptions(config, /*read_only=*/false);
  auto store = *hanabi::replay::ReplayStore::Open(options);
  ReplayBuffer buffer(ReplayServer::BufferOptions(config));
  Check(store->Restore(&buffer).status(), "restore");
  f.restart_s = absl::ToDoubleSeconds(absl::Now() - start);
  if (buffer.size() != n) Check(absl::DataLossError("the store lost episodes"), "restart");
  return f;
}

MDB_env* OpenLmdb(const std::string& dir, unsigned flags) {
  MDB_env* env = nullptr;
  Check(mdb_env_create(&env), "env");
  Check(mdb_env_set_mapsize(env, size_t{16} << 30), "mapsize");
  Check(mdb_env_open(env, dir.c_str(), flags, 0644), "open");
  return env;
}

// LMDB: key = the episode's key, value = priority and the stored episode's bytes; one
// transaction (fsynced at its commit) per `per_request` episodes.
double LmdbInserts(const std::string& dir, const EpisodeSource& episode, int n, int per_request) {
  MDB_env* env = OpenLmdb(dir, 0);
  MDB_dbi dbi;
  const absl::Time start = absl::Now();
  for (int first = 0; first < n; first += per_request) {
    MDB_txn* txn = nullptr;
    Check(mdb_txn_begin(env, nullptr, 0, &txn), "begin");
    Check(mdb_dbi_open(txn, nullptr, 0, &dbi), "dbi");
    for (int i = first; i < std::min(n, first + per_request); ++i) {
      auto stored = episode(i);
      std::string value(sizeof(double), '\0');
      const double priority = stored->rest.initial_priority();
      std::memcpy(value.data(), &priority, sizeof(priority));
      value += stored->Serialize();
      uint64_t key = static_cast<uint64_t>(i);
      MDB_val k{sizeof(key), &key}, v{value.size(), value.data()};
      Check(mdb_put(txn, dbi, &k, &v, 0), "put");
    }
    Check(mdb_txn_commit(txn), "commit");  // fsyncs the data and the meta page
  }
  const double rate = n / absl::ToDoubleSeconds(absl::Now() - start);
  mdb_env_close(env);
  return rate;
}

// A restart from LMDB: every entry read, validated and restored into a buffer.
double LmdbRestart(const std::string& dir, const hanabi_sad::RunConfig& config, int n) {
  const hanabi::GameShape shape = *hanabi::SequenceShapeOf(config);
  const absl::Time start = absl::Now();
  MDB_env* env = OpenLmdb(dir, MDB_RDONLY);
  MDB_txn* txn = nullptr;
  Check(mdb_txn_begin(env, nullptr, MDB_RDONLY, &txn), "begin");
  MDB_dbi dbi;
  Check(mdb_dbi_open(txn, nullptr, 0, &dbi), "dbi");
  MDB_cursor* cursor = nullptr;
  Check(mdb_cursor_open(txn, dbi, &cursor), "cursor");
  ReplayBuffer buffer(ReplayServer::BufferOptions(config));
  MDB_val k, v;
  for (int rc = mdb_cursor_get(cursor, &k, &v, MDB_FIRST); rc == 0;
       rc = mdb_cursor_get(cursor, &k, &v, MDB_NEXT)) {
    uint64_t key;
    std::memcpy(&key, k.mv_data, sizeof(key));
    double priority;
    std::memcpy(&priority, v.mv_data, sizeof(priority));
    auto stored =
        *StoredEpisode::Parse(std::string(static_cast<const char*>(v.mv_data) + 8, v.mv_size - 8));
    hanabi_sad::Episode e;
    stored->Expand(&e);
    Check(hanabi::ValidateEpisode(e, shape, nullptr), "validation");
    buffer.RestoreLogged(key, priority, std::move(stored));
  }
  mdb_cursor_close(cursor);
  mdb_txn_abort(txn);
  mdb_env_close(env);
  const double seconds = absl::ToDoubleSeconds(absl::Now() - start);
  if (buffer.size() != n) Check(absl::DataLossError("LMDB lost episodes"), "restart");
  return seconds;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Compares the replay's store with LMDB: durable insert rate and restart time. Prints "
      "JSON.");
  absl::ParseCommandLine(argc, argv);
  spdlog::set_level(spdlog::level::warn);
  const int n = absl::GetFlag(FLAGS_episodes);
  const int per_request = absl::GetFlag(FLAGS_request_episodes);
  std::string dir = absl::GetFlag(FLAGS_dir);
  if (dir.empty()) dir = (std::filesystem::temp_directory_path() / "store_bench").string();
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir + "/replay");
  std::filesystem::create_directories(dir + "/lmdb");
  auto config = *hanabi::ResolveRunConfig(
      "", {absl::StrCat("replay.capacity=", n), "replay.min_size_to_sample=1",
           absl::StrCat("replay.checkpoint_path=", dir, "/replay/replay.ckpt")});
  const EpisodeSource episode;
  const StoreFigures replay = MeasureReplayStore(config, episode, n, per_request);
  StoreFigures lmdb;
  lmdb.insert_per_s = LmdbInserts(dir + "/lmdb", episode, n, per_request);
  lmdb.restart_s = LmdbRestart(dir + "/lmdb", config, n);
  const int64_t replay_bytes = BytesIn(dir + "/replay"), lmdb_bytes = BytesIn(dir + "/lmdb");
  std::filesystem::remove_all(dir);
  std::printf(
      "{\n  \"episodes\": %d,\n  \"request_episodes\": %d,\n"
      "  \"replay_store\": {\"durable_insert_episodes_per_s\": %.0f, \"checkpoint_s\": %.2f, "
      "\"restart_s\": %.2f, \"bytes_on_disk\": %lld},\n"
      "  \"lmdb\": {\"durable_insert_episodes_per_s\": %.0f, \"restart_s\": %.2f, "
      "\"bytes_on_disk\": %lld}\n}\n",
      n, per_request, replay.insert_per_s, replay.checkpoint_s, replay.restart_s,
      static_cast<long long>(replay_bytes), lmdb.insert_per_s, lmdb.restart_s,
      static_cast<long long>(lmdb_bytes));
  return 0;
}
