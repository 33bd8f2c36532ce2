# The game engine: HLE-exact Hanabi (parameters, presets, moves, rules, HLE's random draws,
# observation encodings, Other-Play's colour permutations), the SAD paper's two-step matrix game
# and the Other-Play paper's lever game, all behind the `Environment` interface of
# environment.h. Depends on Abseil only.
add_project_library(hanabi_engine
  SOURCES
    hanabi_game.cc
    hanabi_state.cc
    hle_random.cc
    bit_fields.cc
    hanabi_encoding.cc
    hanabi_env.cc
    matrix_game.cc
    lever_game.cc
    color_permutation.cc
  HEADERS environment.h
  DEPS
    hanabi_base absl::status absl::statusor absl::strings absl::span)

add_project_test(hanabi_engine_test
  SOURCES hanabi_game_test.cc hanabi_state_test.cc hle_random_test.cc hanabi_encoding_test.cc
          bit_fields_test.cc
          hanabi_env_test.cc hanabi_env_shuffle_test.cc matrix_game_test.cc lever_game_test.cc
  DEPS hanabi_engine
  LABELS unit sanitize)

add_project_executable(hanabi_benchmark
  SOURCES hanabi_benchmark.cc
  DEPS hanabi_engine benchmark::benchmark)

add_project_executable(hanabi_sample_game
  SOURCES hanabi_sample_game_main.cc
  DEPS hanabi_engine)

# Other-Play's move mapping, also against the reference's recorded sad_op_* traces.
add_project_test(color_permutation_test
  SOURCES color_permutation_test.cc
  DEPS hanabi_engine hanabi_data_files nlohmann_json::nlohmann_json
  LABELS unit)
target_compile_definitions(color_permutation_test PRIVATE
  HANABI_TRACES_DIR="${HANABI_SHARED_DIR}/conformance/traces")
