# libFuzzer targets for every decoder of outside input (see docs/development.md, Fuzzing). Each
# NAME_fuzzer.cc defines LLVMFuzzerTestOneInput.
#
# In a HANABI_FUZZ build (deploy/fuzz.sh: clang, sanitizers) each is linked with libFuzzer and
# registered as the test NAME_fuzzer, labels `fuzz` and `slow`, fuzzing from its seed corpus: with
# HANABI_FUZZ_SECONDS 0 (the default, what CI runs) its RUNS inputs from seed 1, about a minute
# here and the same inputs on every machine, so that CI passes or fails on the code alone;
# otherwise that many seconds from a random seed, to explore. In an ordinary build each is linked with replay_inputs_main.cc and registered
# as NAME_fuzz_inputs, label `unit`: its seed corpus and every input that once crashed it
# (regressions/NAME/) run once, so they stay regression tests in the default run.
add_project_library(hanabi_fuzz_support
  SOURCES fuzz_support.cc
  DEPS hanabi_wire absl::status absl::strings)
target_compile_definitions(hanabi_fuzz_support PRIVATE HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

set(HANABI_FUZZ_SECONDS 0 CACHE STRING
    "Seconds each fuzz test fuzzes from a random seed; 0: its fixed runs from seed 1")
add_custom_target(fuzzers)

# add_fuzz_target(NAME RUNS n DEPS ... [CORPUS dir ...]): NAME_fuzzer.cc, seeded from
# corpus/NAME and any further CORPUS directories; RUNS inputs make about a minute on this
# project's 2-core machine.
function(add_fuzz_target name)
  cmake_parse_arguments(ARG "" "RUNS" "DEPS;CORPUS" ${ARGN})
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} ${ARG_CORPUS})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  set(target ${name}_fuzzer)
  if(HANABI_FUZZ)
    add_project_executable(${target} SOURCES ${target}.cc DEPS hanabi_fuzz_support ${ARG_DEPS})
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    # New inputs go to the build tree's corpus (libFuzzer writes to the first directory);
    # crashes to NAME-crash-... in the build tree, which the test's output names.
    set(work ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
    file(MAKE_DIRECTORY ${work})
    if(HANABI_FUZZ_SECONDS GREATER 0)
      set(budget -max_total_time=${HANABI_FUZZ_SECONDS})
      math(EXPR timeout "${HANABI_FUZZ_SECONDS} * 2 + 120")
    else()
      # deploy/fuzz.sh empties the work corpora first, so that earlier runs do not count.
      set(budget -runs=${ARG_RUNS} -seed=1)
      set(timeout 600)
    endif()
    add_test(NAME ${target}
             COMMAND ${target} ${budget} -timeout=10 -rss_limit_mb=4096 -print_final_stats=1
                     -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/${name}- ${work} ${inputs})
    # `slow` too: a minute or more each, never part of the default run.
    set_tests_properties(${target} PROPERTIES LABELS "fuzz;slow" TIMEOUT ${timeout})
  else()
    add_project_executable(${target}
      SOURCES ${target}.cc replay_inputs_main.cc
      DEPS hanabi_fuzz_support ${ARG_DEPS})
    add_test(NAME ${name}_fuzz_inputs COMMAND ${target} ${inputs})
    set_tests_properties(${name}_fuzz_inputs PROPERTIES LABELS unit TIMEOUT 60)
  endif()
  add_dependencies(fuzzers ${target})
endfunction()

add_fuzz_target(episode RUNS 500000 DEPS hanabi_training_batch hanabi_replay_storage)
add_fuzz_target(replay_checkpoint RUNS 150000 DEPS hanabi_replay_storage)
add_fuzz_target(write_ahead_log RUNS 150000 DEPS hanabi_replay_storage)
add_fuzz_target(run_config RUNS 100000 DEPS hanabi_model CORPUS ${PROJECT_SOURCE_DIR}/deploy/configs)
add_fuzz_target(weights RUNS 500000 DEPS hanabi_model)

if(NOT HANABI_FUZZ)
  add_project_executable(make_fuzz_seeds
    SOURCES make_fuzz_seeds.cc
    DEPS hanabi_fuzz_support hanabi_replay_storage hanabi_model hanabi_test_support)
  target_compile_definitions(make_fuzz_seeds PRIVATE HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()
