# The system's benches: each a thin main over the libraries, printing its figures as JSON
# (docs/benchmarks.md). They start the real services as children where they measure them, so
# they depend on those executables; the services' folders need none of this.
# (The Google Benchmark micro-benchmarks of one library sit beside it, as its unit tests do.)

# A TCP proxy that delays every byte: a network with a round trip, on loopback.
add_project_library(hanabi_delaying_proxy
  SOURCES delaying_proxy.cc
  DEPS absl::status absl::statusor absl::strings absl::synchronization absl::time)

# A real replay_server over loopback: inserts through the actor's EpisodeSender (also via the
# delaying proxy), sampling, resident memory per episode, durability's cost.
add_project_executable(replay_bench
  SOURCES replay_bench_main.cc
  DEPS hanabi_episode_sender hanabi_delaying_proxy hanabi_engine hanabi_wire hanabi_proto
       hanabi_rpc hanabi_test_support absl::flags absl::flags_parse absl::flags_usage)
add_dependencies(replay_bench replay_server)

# The replay's durable store against LMDB (the measurement behind keeping the store). Only
# where Debian's liblmdb-dev is installed: not a dependency.
find_library(LMDB_LIBRARY lmdb)
find_path(LMDB_INCLUDE_DIR lmdb.h)
if(LMDB_LIBRARY AND LMDB_INCLUDE_DIR)
  add_project_executable(store_bench
    SOURCES store_bench_main.cc
    DEPS hanabi_replay_service hanabi_test_support absl::flags absl::flags_parse
         absl::flags_usage ${LMDB_LIBRARY})
endif()

# The actor's acting loop against the ceiling of its batched forward pass.
add_project_executable(actor_bench
  SOURCES actor_bench_main.cc
  DEPS hanabi_actor absl::flags absl::flags_parse)

# The learner's updates/s against a real replay_server: the trainer's ceiling, then the
# pipeline that feeds it.
add_project_executable(learner_bench
  SOURCES learner_bench_main.cc
  DEPS hanabi_learner hanabi_test_support absl::flags absl::flags_parse absl::flags_usage)
add_dependencies(learner_bench replay_server)

# N simulated actors against a real replay_server and learner (children): what a swarm of
# actors costs the services.
add_project_executable(actor_swarm
  SOURCES actor_swarm_main.cc
  DEPS hanabi_simulated_actor hanabi_actor hanabi_test_support absl::flags absl::flags_parse
       absl::flags_usage)
add_dependencies(actor_swarm replay_server learner)
# The swarm bench stays runnable (about 10 s): 4 actors for 3 s on the smallest game, which
# must insert, pull weights and fail no call (the figures themselves are docs/benchmarks.md's,
# not a test's). Sampling starts at 16 episodes: the 4 actors offer 20 a second, so the learner
# publishes well within the 3 s even on a loaded machine (at 64 it sometimes had not).
add_test(NAME actor_swarm_smoke_test
         COMMAND actor_swarm --actors 4 --seconds 3 --episodes_per_s 5
                 --config ${PROJECT_SOURCE_DIR}/deploy/configs/sad_2p_cpu.textproto
                 --set game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.min_size_to_sample=16,learner.batch_size=16,learner.publish_interval=2,actor.weights_poll_s=0.2)
set_tests_properties(actor_swarm_smoke_test PROPERTIES LABELS integration TIMEOUT 60
  PASS_REGULAR_EXPRESSION "\"inserts_per_s\": [1-9][0-9.]*.*\"weights_pulls\": [1-9][0-9]*.*\"errors\": 0}")
