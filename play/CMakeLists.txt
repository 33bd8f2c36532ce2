# play: a person plays Hanabi with a trained agent in a browser. The game between them
# (play_game.h), what the person may see of it (game_view.h), the page (play_page.h) and its
# server (play_server.h); the play command (play_tool.h).
add_project_library(hanabi_play
  SOURCES play_game.cc game_view.cc play_page.cc play_server.cc play_tool.cc
  DEPS hanabi_engine hanabi_export hanabi_wire hanabi_model hanabi_http hanabi_evaluate_tool
       torch absl::status absl::statusor absl::strings absl::synchronization absl::time
       spdlog::spdlog nlohmann_json::nlohmann_json)

add_project_executable(play
  SOURCES play_main.cc
  DEPS hanabi_play hanabi_rpc absl::flags absl::flags_parse absl::flags_usage)

add_project_test(play_game_test
  SOURCES play_game_test.cc
  DEPS hanabi_play GTest::gmock
  LABELS unit)
