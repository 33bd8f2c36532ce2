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

# Over in-process channels; but EpisodeSenderTcpTest needs loopback TCP (a server restarted on
# its port, requests buffered by the transport), so it runs as its own test, labelled
# integration.
add_project_test(actor_test
  SOURCES inference_batcher_test.cc episode_sender_test.cc
  DEPS hanabi_actor hanabi_replay_server hanabi_wire hanabi_test_support
  LABELS unit
  ARGS --gtest_filter=-EpisodeSenderTcpTest.*)
add_test(NAME episode_sender_tcp_test
         COMMAND actor_test --gtest_filter=EpisodeSenderTcpTest.*)
set_tests_properties(episode_sender_tcp_test PROPERTIES LABELS integration TIMEOUT 60)

add_project_test(actor_run_test
  SOURCES actor_test.cc
  DEPS hanabi_actor hanabi_learner hanabi_replay_server hanabi_wire
  LABELS unit)

add_project_executable(actor_bench
  SOURCES actor_bench_main.cc
  DEPS hanabi_actor absl::flags absl::flags_parse)

# N simulated actors against a real replay_server and learner (children): what a swarm of
# actors costs the services. Prints JSON.
add_project_executable(actor_swarm
  SOURCES actor_swarm_main.cc
  DEPS hanabi_actor hanabi_test_support absl::flags absl::flags_parse absl::flags_usage)
add_dependencies(actor_swarm replay_server learner)
# The swarm bench stays runnable (about 10 s): 4 actors for 3 s on the smallest game, which must insert,
# pull weights and fail no call (the figures themselves are the README's, not a test's).
add_test(NAME actor_swarm_smoke_test
         COMMAND actor_swarm --actors 4 --seconds 3 --episodes_per_s 5
                 --config ${PROJECT_SOURCE_DIR}/deploy/configs/sad_2p_cpu.textproto
                 --set game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.min_size_to_sample=64,learner.batch_size=16,learner.publish_interval=2,actor.weights_poll_s=0.2)
set_tests_properties(actor_swarm_smoke_test PROPERTIES LABELS integration TIMEOUT 60
  PASS_REGULAR_EXPRESSION "\"inserts_per_s\": [1-9][0-9.]*.*\"weights_pulls\": [1-9][0-9]*.*\"errors\": 0}")
