# The replay's storage, as Reverb splits its table and chunk store from its gRPC service: the
# episodes in memory (the buffer, its priority sum tree, the rate limiter) and on disk (the
# checksummed files, the write-ahead log, the durable store), with no gRPC of its own.
add_project_library(hanabi_replay_storage
  SOURCES priority_sum_tree.cc stored_episode.cc rate_limiter.cc replay_buffer.cc
          write_ahead_log.cc replay_store.cc
  DEPS hanabi_base hanabi_files hanabi_wire hanabi_proto absl::synchronization absl::flat_hash_map
       absl::flat_hash_set absl::cleanup absl::time spdlog::spdlog ZLIB::ZLIB)

add_project_test(write_ahead_log_test
  SOURCES write_ahead_log_test.cc
  DEPS hanabi_replay_storage hanabi_test_support
  LABELS unit sanitize)

add_project_test(priority_sum_tree_test
  SOURCES priority_sum_tree_test.cc
  DEPS hanabi_replay_storage
  LABELS unit sanitize)

add_project_test(replay_buffer_test
  SOURCES replay_buffer_test.cc stored_episode_test.cc rate_limiter_test.cc
  DEPS hanabi_replay_storage hanabi_test_support
  LABELS unit sanitize)

