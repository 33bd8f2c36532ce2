# The actor: games stepped in lockstep by threads, one batched forward pass for all of them,
# episodes streamed to the replay server, weights pulled from the learner.
# The episode stream to the replay server, torch-free (replay_bench measures it).
add_project_library(hanabi_episode_sender
  SOURCES episode_sender.cc
  DEPS hanabi_proto hanabi_grpc_security absl::strings absl::synchronization absl::time
       spdlog::spdlog)

add_project_library(hanabi_actor
  SOURCES inference_batcher.cc actor.cc
  DEPS hanabi_episode_sender hanabi_game_group hanabi_model_weights hanabi_r2d2_net hanabi_proto
       hanabi_grpc_security torch absl::status absl::statusor absl::strings
       absl::synchronization absl::time spdlog::spdlog)

add_project_executable(actor
  SOURCES actor_main.cc
  DEPS hanabi_actor absl::flags absl::flags_parse absl::flags_usage)

add_project_test(actor_test
  SOURCES inference_batcher_test.cc episode_sender_test.cc
  DEPS hanabi_actor hanabi_replay_server hanabi_run_config
  LABELS unit)

# In-process, but over loopback TCP: the actor dials the services' addresses.
add_project_test(actor_run_test
  SOURCES actor_test.cc
  DEPS hanabi_actor hanabi_learner hanabi_replay_server hanabi_run_config
  LABELS unit)

add_project_executable(actor_bench
  SOURCES actor_bench_main.cc
  DEPS hanabi_actor absl::flags absl::flags_parse)
