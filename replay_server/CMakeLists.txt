# The replay server: prioritized replay of whole episodes over gRPC.
add_project_library(hanabi_replay
  SOURCES priority_sum_tree.cc stored_episode.cc rate_limiter.cc replay_buffer.cc file_system.cc
          checksummed_file.cc write_ahead_log.cc replay_store.cc replay_service.cc
  HEADERS byte_io.h
  DEPS hanabi_wire hanabi_proto hanabi_rpc absl::synchronization absl::flat_hash_map
       absl::flat_hash_set absl::cleanup absl::time spdlog::spdlog
       ZLIB::ZLIB)

add_project_test(write_ahead_log_test
  SOURCES write_ahead_log_test.cc
  DEPS hanabi_replay hanabi_test_support
  LABELS unit sanitize)

add_project_test(priority_sum_tree_test
  SOURCES priority_sum_tree_test.cc
  DEPS hanabi_replay
  LABELS unit sanitize)

add_project_test(replay_buffer_test
  SOURCES replay_buffer_test.cc checksummed_file_test.cc stored_episode_test.cc
          rate_limiter_test.cc
  DEPS hanabi_replay hanabi_test_support
  LABELS unit sanitize)

add_project_test(checksummed_file_large_test
  SOURCES checksummed_file_large_test.cc
  DEPS hanabi_replay
  LABELS slow)

add_project_library(hanabi_replay_server
  SOURCES replay_server.cc
  DEPS hanabi_replay spdlog::spdlog)

add_project_executable(replay_server
  SOURCES replay_server_main.cc
  DEPS hanabi_replay_server absl::flags absl::flags_parse absl::flags_usage)

# The store: on disk (its lock, its audit, what it restores), and under simulated crashes at
# every write boundary (an in-memory file layer).
add_project_test(replay_store_test
  SOURCES replay_store_test.cc replay_store_crash_test.cc
  DEPS hanabi_replay_server hanabi_test_support
  LABELS unit sanitize)

add_project_test(replay_service_test
  SOURCES replay_service_test.cc
  DEPS hanabi_replay_server hanabi_test_support
  LABELS unit sanitize)

add_project_executable(replay_bench
  SOURCES replay_bench_main.cc
  DEPS hanabi_wire hanabi_proto hanabi_test_support hanabi_episode_sender absl::flags
       absl::flags_parse absl::flags_usage)
add_dependencies(replay_bench replay_server)

# The replay's store against LMDB (the measurement behind keeping the store; README, the
# durability figures). Only where Debian's liblmdb-dev is installed: not a dependency.
find_library(LMDB_LIBRARY lmdb)
find_path(LMDB_INCLUDE_DIR lmdb.h)
if(LMDB_LIBRARY AND LMDB_INCLUDE_DIR)
  add_project_executable(store_bench
    SOURCES store_bench_main.cc
    DEPS hanabi_replay_server hanabi_test_support absl::flags absl::flags_parse
         absl::flags_usage ${LMDB_LIBRARY})
endif()
