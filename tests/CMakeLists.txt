# Reading the shared test data (gzip or plain files, directories of them).
add_project_library(hanabi_data_files
  SOURCES data_files.cc
  DEPS absl::status absl::statusor absl::strings ZLIB::ZLIB)

add_subdirectory(conformance)
add_subdirectory(reference)
add_subdirectory(fuzz)
add_subdirectory(in_process)
add_subdirectory(play)

# A file system in memory that loses its power on purpose (crashing_file_system.h): the crash
# tests of the replay's store and the learner's checkpoints.
add_project_library(hanabi_crashing_file_system
  SOURCES crashing_file_system.cc
  DEPS hanabi_files absl::synchronization absl::strings)

# One simulated actor: every call a real actor makes, without its games (simulated_actor.h),
# for bench/actor_swarm; actor_test checks its calls against a real actor's.
add_project_library(hanabi_simulated_actor
  SOURCES simulated_actor.cc
  DEPS hanabi_episode_sender hanabi_model hanabi_wire hanabi_proto hanabi_base)

# Shared fixtures: played episodes (episode_fixtures.h), the real executables run as children,
# a replay client. GoogleTest-free, so that the benchmarks use them too; no production library
# may link it (checked at the end of the top CMakeLists.txt).
add_project_library(hanabi_test_support
  SOURCES child_process.cc replay_test_client.cc episode_fixtures.cc poll_until.cc
          process_figures.cc http_clients.cc extreme_values.cc
  DEPS hanabi_wire hanabi_proto absl::status absl::statusor absl::time absl::strings)

# The fixture of the tests that run the whole system as processes (GoogleTest's, so apart from
# hanabi_test_support).
add_project_interface_library(hanabi_system_fixture
  HEADERS integration/system_fixture.h
  DEPS hanabi_test_support hanabi_rpc hanabi_proto GTest::gtest)

add_project_test(replay_server_restart_test
  SOURCES integration/replay_server_restart_test.cc
  DEPS hanabi_test_support hanabi_wire hanabi_proto
  LABELS integration
  TIMEOUT 120)
target_compile_definitions(replay_server_restart_test PRIVATE
  REPLAY_SERVER_BINARY="$<TARGET_FILE:replay_server>")
add_dependencies(replay_server_restart_test replay_server)

add_project_test(learner_trains_from_replay_test
  SOURCES integration/learner_trains_from_replay_test.cc
  DEPS hanabi_test_support hanabi_wire hanabi_proto
  LABELS integration
  TIMEOUT 300)
target_compile_definitions(learner_trains_from_replay_test PRIVATE
  REPLAY_SERVER_BINARY="$<TARGET_FILE:replay_server>" LEARNER_BINARY="$<TARGET_FILE:learner>")
add_dependencies(learner_trains_from_replay_test replay_server learner)

# The build's boundary checks (cmake/project_helpers.cmake) fail on each kind of violation: a
# small fixture project configured once clean and once per violation (a few seconds).
add_test(NAME boundaries_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/cmake/boundaries_test.sh" "${PROJECT_SOURCE_DIR}")
set_tests_properties(boundaries_test PROPERTIES LABELS unit TIMEOUT 120)

# Every command README.md and docs/ quote exists, with the flags it names: the scripts and the
# built tools (tests/docs/docs_commands_test.py), so the docs cannot drift from the code.
add_test(NAME docs_commands_test
         COMMAND python3 "${CMAKE_CURRENT_SOURCE_DIR}/docs/docs_commands_test.py"
                 "${PROJECT_SOURCE_DIR}" "${CMAKE_BINARY_DIR}")
set_tests_properties(docs_commands_test PROPERTIES LABELS unit TIMEOUT 120)

# The deploy scripts and deploy/docker/docker-compose.yml (bash -n, --help, docker-compose
# config); skipped (77) where docker-compose is not installed.
add_test(NAME deploy_files_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/deploy_files_test.sh" "${PROJECT_SOURCE_DIR}")
set_tests_properties(deploy_files_test PROPERTIES LABELS unit TIMEOUT 120 SKIP_RETURN_CODE 77)

# deploy/docker/base_image.sh finds the mirror in both formats of apt sources and says why it
# stops (--print-mirror, stand-ins for docker and debootstrap: no root, no Docker).
add_test(NAME base_image_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/base_image_test.sh" "${PROJECT_SOURCE_DIR}")
set_tests_properties(base_image_test PROPERTIES LABELS unit TIMEOUT 60)

# Secrets never enter an image: the build context that .dockerignore admits, with secrets made
# wherever the docs say, holds no key or token; make_certs.sh refuses the build context.
add_test(NAME docker_context_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/docker_context_test.sh" "${PROJECT_SOURCE_DIR}")
set_tests_properties(docker_context_test PROPERTIES LABELS unit TIMEOUT 60)

# The dashboard in headless Chromium and deploy/plot.sh, on a small run of deploy/local.sh.
add_test(NAME dashboard_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/dashboard_test.sh" "${PROJECT_SOURCE_DIR}"
                 "${CMAKE_BINARY_DIR}")
set_tests_properties(dashboard_test PROPERTIES LABELS integration TIMEOUT 300)

# Three hosts in network namespaces on 198.18.0.0/15, TLS and tokens (about 30 s); skipped (77)
# without root or iproute2.
add_test(NAME multi_host_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/multi_host_test.sh" "${PROJECT_SOURCE_DIR}"
                 "${CMAKE_BINARY_DIR}")
set_tests_properties(multi_host_test PROPERTIES LABELS integration TIMEOUT 300 SKIP_RETURN_CODE 77)

# The network's bad days across three namespaced hosts: each link cut for 60 s by taking it down
# and by dropping its packets silently, then healed; the run goes on within 30 s, nothing
# acknowledged is lost, nothing hangs (about 8 minutes: label slow); skipped (77) without root,
# iproute2 or nftables, failing instead under CI=true.
add_test(NAME partition_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/partition_test.sh" "${PROJECT_SOURCE_DIR}"
                 "${CMAKE_BINARY_DIR}")
set_tests_properties(partition_test PROPERTIES LABELS "integration;slow" TIMEOUT 1200
                     SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)

# The compose file, really up on a local Docker engine: the image built (multi-stage) and
# checked (no secrets, no build tree, uid 10001), 4 actors over TLS in 4 slots, a SIGKILLed
# replay server healed by the restart policy with every acknowledged episode kept, stop and up
# resuming the learner, down -v leaving nothing (20-40 minutes, most of it the image build:
# label slow); skipped (77) without root.
add_test(NAME compose_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/compose_test.sh" "${PROJECT_SOURCE_DIR}")
set_tests_properties(compose_test PROPERTIES LABELS "integration;slow" TIMEOUT 3600
                     SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)

# deploy/k8s rendered with kubectl kustomize and its objects checked; skipped (77) without
# kubectl or python3-yaml.
add_test(NAME k8s_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/k8s_test.sh" "${PROJECT_SOURCE_DIR}"
                 "${CMAKE_BINARY_DIR}")
set_tests_properties(k8s_test PROPERTIES LABELS integration TIMEOUT 120 SKIP_RETURN_CODE 77)

# deploy/local.sh restarts each service after SIGKILL and appends to its logs, and gives up on
# one that keeps dying (about 40 s).
add_test(NAME local_restart_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/local_restart_test.sh" "${PROJECT_SOURCE_DIR}"
                 "${CMAKE_BINARY_DIR}")
set_tests_properties(local_restart_test PROPERTIES LABELS integration TIMEOUT 300)

# Each of the three services killed with SIGKILL once at random moments of a short local.sh run:
# the run finishes, the replay holds every acknowledged episode with its content, the final
# checkpoint evaluates (about 2 minutes; FAULT_UPDATES=N makes the run longer).
add_test(NAME fault_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/fault_test.sh" "${PROJECT_SOURCE_DIR}"
                 "${CMAKE_BINARY_DIR}")
set_tests_properties(fault_test PROPERTIES LABELS integration TIMEOUT 600)

# The hostile clients of the chaos test (tests/chaos/chaos_client_main.cc): poison episodes,
# idle insert streams, a crowd on an HTTP port.
add_project_executable(chaos_client
  SOURCES chaos/chaos_client_main.cc
  DEPS hanabi_test_support hanabi_rpc hanabi_wire hanabi_proto absl::flags absl::flags_parse
       absl::flags_usage)

# The chaos test (slow, 2 x 30 minutes and the evaluations: about 70): deploy/local.sh with two
# actors, a fault every 2-4 minutes (tests/deploy/chaos_test.sh --help lists them), beside a
# fault-free run of the same length; nothing acknowledged lost, no non-finite weights, nothing
# stuck, the score at least 80% of the fault-free run's.
add_test(NAME chaos_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/chaos_test.sh" --minutes 30
                 "${PROJECT_SOURCE_DIR}" "${CMAKE_BINARY_DIR}")
set_tests_properties(chaos_test PROPERTIES LABELS slow TIMEOUT 6000)
add_dependencies(chaos_client replay_server learner actor evaluate health_probe)

# Eight actor processes for 10 minutes on Hanabi-Full: memory bounded, no error, no rejection,
# a steady learner; prints the figures (about 12 minutes; alone, so that nothing else takes its
# cores).
add_test(NAME soak_test
         COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/deploy/soak_test.sh" "${PROJECT_SOURCE_DIR}"
                 "${CMAKE_BINARY_DIR}")
set_tests_properties(soak_test PROPERTIES LABELS "integration;slow" TIMEOUT 1800 RUN_SERIAL TRUE)

# The whole system as processes; its learning threshold (HanabiLearnsToBeatAnUntrainedNetwork)
# runs as its own test, labelled slow.
add_project_test(system_test
  SOURCES integration/system_test.cc
  DEPS hanabi_system_fixture hanabi_test_support hanabi_learner hanabi_model PkgConfig::httplib
  LABELS integration
  TIMEOUT 900
  ARGS --gtest_filter=-SystemTest.HanabiLearnsToBeatAnUntrainedNetwork)
target_compile_definitions(system_test PRIVATE
  REPLAY_SERVER_BINARY="$<TARGET_FILE:replay_server>" LEARNER_BINARY="$<TARGET_FILE:learner>"
  ACTOR_BINARY="$<TARGET_FILE:actor>" EVALUATE_BINARY="$<TARGET_FILE:evaluate>"
  HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(system_test replay_server learner actor evaluate)
# 64 unauthenticated 60 MB calls against the whole system with TLS: refused from their headers,
# the replay's memory unmoved, training on (about 30 s).
add_project_test(hostile_client_test
  SOURCES integration/hostile_client_test.cc
  DEPS hanabi_system_fixture PkgConfig::httplib
  LABELS integration
  TIMEOUT 300)
target_compile_definitions(hostile_client_test PRIVATE
  REPLAY_SERVER_BINARY="$<TARGET_FILE:replay_server>" LEARNER_BINARY="$<TARGET_FILE:learner>"
  ACTOR_BINARY="$<TARGET_FILE:actor>" HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(hostile_client_test replay_server learner actor)

add_test(NAME system_learning_test
         COMMAND system_test --gtest_filter=SystemTest.HanabiLearnsToBeatAnUntrainedNetwork)
set_tests_properties(system_learning_test PROPERTIES LABELS "integration;slow" TIMEOUT 900)

# The matrix game through the whole system, 20 seeds of SAD and IQL (deploy/matrix_table.sh):
# SAD's mean greedy score must reach 9.9 (the paper: 9.97 +/- 0.02). About 10 minutes.
add_test(NAME matrix_table_sad_mean
         COMMAND bash "${PROJECT_SOURCE_DIR}/deploy/matrix_table.sh" --seeds 20 --min_sad_mean 9.9)
set_tests_properties(matrix_table_sad_mean PROPERTIES LABELS "integration;slow" TIMEOUT 3600
                     ENVIRONMENT "SKIP_SETUP=1;BUILD_DIR=${CMAKE_BINARY_DIR}")

# The lever game through the whole system, 10 seeds of self-play and of Other-Play
# (deploy/matrix_table.sh --game lever): Other-Play's cross-play must reach 0.85 (the Other-Play
# paper: about 0.9; self-play's about 0.1). About 6 minutes.
add_test(NAME lever_table_other_play_cross_play
         COMMAND bash "${PROJECT_SOURCE_DIR}/deploy/matrix_table.sh" --game lever --seeds 10
                 --min_op_cross_play 0.85)
set_tests_properties(lever_table_other_play_cross_play PROPERTIES LABELS "integration;slow"
                     TIMEOUT 3600 ENVIRONMENT "SKIP_SETUP=1;BUILD_DIR=${CMAKE_BINARY_DIR}")
