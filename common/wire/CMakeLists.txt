# What travels between the services and what they agree on: the run config every service reads
# (proto/run_config.proto) and the factory of its game; the episode's wire form
# (proto/episode.proto), its recorder, and its validation against a run's game, which the
# replay server runs before storing an episode and the learner before training on one. Depends
# on the engine and the protos; no LibTorch, and neither service's code.
add_project_library(hanabi_wire
  SOURCES run_config.cc episode_recorder.cc episode_validator.cc episode_digest.cc
  HEADERS model_limits.h insert_stream_owner.h
  DEPS hanabi_engine hanabi_proto absl::status absl::strings)

add_project_test(run_config_test
  SOURCES run_config_test.cc
  DEPS hanabi_wire hanabi_test_support
  LABELS unit)
target_compile_definitions(run_config_test PRIVATE HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_project_test(episode_validator_test
  SOURCES episode_validator_test.cc
  DEPS hanabi_wire hanabi_test_support
  LABELS unit sanitize)
