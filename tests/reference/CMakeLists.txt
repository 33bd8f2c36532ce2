# The SAD reference check: the learner and acting code against golden data from the paper's
# own code, as a library, its command-line tool, and tests over every shared golden file.
add_project_library(hanabi_sad_reference
  SOURCES sad_reference.cc
  DEPS hanabi_learner hanabi_model hanabi_data_files
       nlohmann_json::nlohmann_json absl::str_format)

add_project_executable(sad_reference_check
  SOURCES sad_reference_check_main.cc
  DEPS hanabi_sad_reference)

add_project_test(sad_reference_test
  SOURCES sad_reference_test.cc
  DEPS hanabi_sad_reference hanabi_data_files
  LABELS unit)
target_compile_definitions(sad_reference_test PRIVATE
  HANABI_REFERENCE_DIR="${HANABI_SHARED_DIR}/reference/sad_learner")

# Every shared golden file, through the real tool (a process of its own: integration; about
# 2 s here).
add_test(NAME sad_reference_check_all
         COMMAND sad_reference_check "${HANABI_SHARED_DIR}/reference/sad_learner")
set_tests_properties(sad_reference_check_all PROPERTIES LABELS integration TIMEOUT 30)

# The reference's agents (shared/reference/sad_agents): import, export, network outputs and
# every evaluation game, and a learner started from one (in-process; about 8 s here).
add_project_test(sad_agents_test
  SOURCES sad_agents_test.cc
  DEPS hanabi_reference_agents hanabi_data_files nlohmann_json::nlohmann_json
  LABELS unit
  TIMEOUT 60)
target_compile_definitions(sad_agents_test PRIVATE
  HANABI_SAD_AGENTS_DIR="${HANABI_SHARED_DIR}/reference/sad_agents")

# The exported files loaded by PyTorch itself (Debian's python3-torch, which deploy/setup.sh
# installs for the tests) as the reference's utils.load_weight loads them: each golden agent
# imported, exported, and loaded strictly into a module of the reference's layout, tensor for
# tensor equal to the golden file. Runs the real tools (integration; about 7 s here).
add_test(NAME pthw_torch_load
         COMMAND "${CMAKE_CURRENT_SOURCE_DIR}/pthw_torch_load_test.sh"
                 $<TARGET_FILE:import_reference> $<TARGET_FILE:export_reference>
                 "${HANABI_SHARED_DIR}/reference/sad_agents")
set_tests_properties(pthw_torch_load PROPERTIES LABELS integration TIMEOUT 30)
