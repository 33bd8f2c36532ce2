# The HLE conformance replayer: a library, its command-line tool, and tests that run it over
# every shared trace.
add_project_library(hanabi_trace_replayer
  SOURCES trace_replayer.cc
  DEPS hanabi_engine hanabi_data_files nlohmann_json::nlohmann_json)

add_project_executable(hanabi_conformance
  SOURCES hanabi_conformance_main.cc
  DEPS hanabi_trace_replayer)

add_project_test(trace_replayer_test
  SOURCES trace_replayer_test.cc
  DEPS hanabi_trace_replayer ZLIB::ZLIB
  LABELS unit)
target_compile_definitions(trace_replayer_test PRIVATE
  HANABI_TRACES_DIR="${HANABI_SHARED_DIR}/conformance/traces")

# Every shared trace, through the real tool (a process of its own: integration; about 2 s
# here). It fails when the directory holds no traces.
add_test(NAME hanabi_conformance_all_traces
         COMMAND hanabi_conformance "${HANABI_SHARED_DIR}/conformance/traces")
set_tests_properties(hanabi_conformance_all_traces PROPERTIES LABELS integration TIMEOUT 30)
