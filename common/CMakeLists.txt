# The game engine: HLE-exact Hanabi and the matrix game. Depends on Abseil only.
add_project_library(hanabi_engine
  SOURCES
    hanabi_game.cc
    hanabi_state.cc
    hle_random.cc
    bit_fields.cc
    hanabi_encoding.cc
    hanabi_env.cc
    matrix_game.cc
  DEPS
    absl::status absl::statusor absl::strings absl::span)

add_project_test(hanabi_engine_test
  SOURCES hanabi_game_test.cc hanabi_state_test.cc hle_random_test.cc hanabi_encoding_test.cc
          hanabi_env_test.cc matrix_game_test.cc
  DEPS hanabi_engine
  LABELS unit sanitize)

add_project_executable(hanabi_benchmark
  SOURCES hanabi_benchmark.cc
  DEPS hanabi_engine benchmark::benchmark)

add_project_executable(hanabi_sample_game
  SOURCES hanabi_sample_game_main.cc
  DEPS hanabi_engine)

# Played games in hanab.live's JSON replay format. Apart from the engine so that the engine
# stays Abseil-only; the JSON writer is private to it.
add_project_library(hanabi_export
  SOURCES hanab_live_export.cc
  DEPS hanabi_engine)
target_link_libraries(hanabi_export PRIVATE nlohmann_json::nlohmann_json)

add_project_test(hanab_live_export_test
  SOURCES hanab_live_export_test.cc
  DEPS hanabi_export nlohmann_json::nlohmann_json
  LABELS unit)

# The run config every service reads (proto/run_config.proto) and the factory of its game.
add_project_library(hanabi_run_config
  SOURCES run_config.cc episode_recorder.cc port_file.cc
  DEPS hanabi_engine hanabi_proto)

# The episode's wire contract (proto/episode.proto) against a run's game: what the replay server
# checks before storing one and the learner before training on it. Neither service's code.
add_project_library(hanabi_episode_format
  SOURCES episode_validator.cc
  DEPS hanabi_run_config hanabi_proto absl::status absl::strings)

add_project_test(episode_validator_test
  SOURCES episode_validator_test.cc
  DEPS hanabi_episode_format
  LABELS unit sanitize)

add_project_test(run_config_test
  SOURCES run_config_test.cc
  DEPS hanabi_run_config
  LABELS unit)
target_compile_definitions(run_config_test PRIVATE HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The recurrent Q-network (LibTorch), shared by the actor and the learner.
add_project_library(hanabi_r2d2_net
  SOURCES r2d2_net.cc
  DEPS torch absl::status absl::statusor absl::strings)

add_project_test(r2d2_net_test
  SOURCES r2d2_net_test.cc
  DEPS hanabi_r2d2_net
  LABELS unit)

add_project_executable(r2d2_net_benchmark
  SOURCES r2d2_net_benchmark.cc
  DEPS hanabi_r2d2_net benchmark::benchmark)

# Network weights on the wire (learner -> actors) and the network a run config describes.
add_project_library(hanabi_model_weights
  SOURCES model_weights.cc net_options.cc
  DEPS hanabi_r2d2_net hanabi_run_config hanabi_proto hanabi_grpc_security)

add_project_test(model_weights_test
  SOURCES model_weights_test.cc
  DEPS hanabi_model_weights
  LABELS unit)

add_project_test(blocking_queue_test
  SOURCES blocking_queue_test.cc
  DEPS absl::synchronization absl::time
  LABELS unit)

# Replay priorities with the reference's float constants (actor and learner). Torch-free.
add_project_library(hanabi_priority
  SOURCES priority.cc
  DEPS absl::span)

add_project_test(priority_test
  SOURCES priority_test.cc
  DEPS hanabi_priority
  LABELS unit)

# K games stepped in lockstep by one policy (actor, evaluation), and greedy evaluation.
add_project_library(hanabi_game_group
  SOURCES game_group.cc
  DEPS hanabi_run_config hanabi_priority)

add_project_library(hanabi_evaluation
  SOURCES evaluation.cc
  DEPS hanabi_game_group hanabi_r2d2_net)

add_project_test(game_group_test
  SOURCES game_group_test.cc evaluation_test.cc
  DEPS hanabi_evaluation hanabi_model_weights
  LABELS unit)

# The gRPC toolkit: TLS and bearer tokens for every service and client, from one secrets
# directory (deploy/make_certs.sh), the --secrets / --insecure flags of the executables, client
# channels with the run's limits, and grpc_support.h (Status both ways, retryable failures, the
# wait for a service).
add_project_library(hanabi_grpc_security
  SOURCES grpc_security.cc security_flags.cc
  DEPS gRPC::grpc++ absl::status absl::statusor absl::strings absl::flags absl::time
       spdlog::spdlog)

# Integration: it runs deploy/make_certs.sh (openssl) for its certificates.
add_project_test(grpc_security_test
  SOURCES grpc_security_test.cc
  DEPS hanabi_grpc_security hanabi_proto GTest::gmock
  LABELS integration)
target_compile_definitions(grpc_security_test PRIVATE HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# An exec health probe over TLS (Kubernetes' own gRPC probes cannot speak TLS).
add_project_executable(health_probe
  SOURCES health_probe_main.cc
  DEPS hanabi_grpc_security absl::flags_parse absl::flags_usage)
