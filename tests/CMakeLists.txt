add_subdirectory(conformance)

# Shared fixtures for tests that run the real executables.
add_project_library(hanabi_test_support
  SOURCES child_process.cc replay_test_client.cc
  DEPS hanabi_proto absl::status absl::statusor absl::time absl::strings)

add_project_test(replay_server_restart_test
  SOURCES integration/replay_server_restart_test.cc
  DEPS hanabi_test_support hanabi_run_config hanabi_proto
  LABELS integration
  TIMEOUT 120)
target_compile_definitions(replay_server_restart_test PRIVATE
  REPLAY_SERVER_BINARY="$<TARGET_FILE:replay_server>")
add_dependencies(replay_server_restart_test replay_server)

add_project_test(learner_trains_from_replay_test
  SOURCES integration/learner_trains_from_replay_test.cc
  DEPS hanabi_test_support hanabi_run_config hanabi_proto
  LABELS integration
  TIMEOUT 300)
target_compile_definitions(learner_trains_from_replay_test PRIVATE
  REPLAY_SERVER_BINARY="$<TARGET_FILE:replay_server>" LEARNER_BINARY="$<TARGET_FILE:learner>")
add_dependencies(learner_trains_from_replay_test replay_server learner)
