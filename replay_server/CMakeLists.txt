# The replay server: prioritized replay of whole episodes over gRPC. The storage is its own
# library (storage/); this folder is the service over it and the server's life cycle.
add_subdirectory(storage)

add_project_library(hanabi_replay_service
  SOURCES insert_streams.cc replay_service.cc replay_server.cc
  DEPS hanabi_replay_storage hanabi_wire hanabi_proto hanabi_rpc absl::cleanup absl::strings
       absl::synchronization absl::time spdlog::spdlog)

add_project_executable(replay_server
  SOURCES replay_server_main.cc
  DEPS hanabi_replay_service absl::flags absl::flags_parse absl::flags_usage)

# The store as the server configures it: on disk (its lock, its audit, what it restores), and
# under simulated crashes at every write boundary (an in-memory file layer).
add_project_test(replay_store_test
  SOURCES replay_store_test.cc replay_store_crash_test.cc
  DEPS hanabi_replay_service hanabi_test_support hanabi_crashing_file_system
  LABELS unit sanitize)

add_project_test(replay_service_test
  SOURCES replay_service_test.cc
  DEPS hanabi_replay_service hanabi_test_support
  LABELS unit sanitize)
