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
