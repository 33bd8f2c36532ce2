# The HTTP(S) server of the project's pages (the learner's dashboard and status, the play
# page): one event loop over every connection, TLS, bearer tokens, bounded connections, request
# heads, bodies, time and workers (http_server.h). No protos, no LibTorch.
add_project_library(hanabi_http
  SOURCES http_server.cc page_token.cc
  DEPS hanabi_rpc absl::status absl::statusor absl::strings absl::synchronization absl::time
       spdlog::spdlog)
# Private: OpenSSL's headers stay out of the servers (http_server.h hides them).
target_link_libraries(hanabi_http PRIVATE OpenSSL::SSL OpenSSL::Crypto)

add_project_test(http_server_test
  SOURCES http_server_test.cc
  DEPS hanabi_http hanabi_test_support GTest::gmock
  LABELS unit)
