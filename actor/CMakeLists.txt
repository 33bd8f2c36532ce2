# The actor: games stepped in lockstep by threads, one batched forward pass for all of them,
# episodes streamed to the replay server, weights pulled from the learner.
# The episode stream to the replay server, torch-free (replay_bench measures it).
add_project_library(hanabi_episode_sender
  SOURCES episode_sender.cc
  DEPS hanabi_proto hanabi_rpc hanabi_wire absl::strings absl::synchronization absl::time
       spdlog::spdlog)

add_project_library(hanabi_actor
  SOURCES inference_batcher.cc actor.cc
  DEPS hanabi_base hanabi_episode_sender hanabi_model hanabi_proto hanabi_wire
       hanabi_rpc torch absl::status absl::statusor absl::strings
       absl::synchronization absl::time spdlog::spdlog)

add_project_executable(actor
  SOURCES actor_main.cc
  DEPS hanabi_actor absl::flags absl::flags_parse absl::flags_usage)

add_project_test(inference_batcher_test
  SOURCES inference_batcher_test.cc
  DEPS hanabi_actor
  LABELS unit)
