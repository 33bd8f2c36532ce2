# The HTTP(S) server of the project's pages (the learner's dashboard and status, the play
# page): routes, TLS, bearer tokens, bounded bodies and workers (http_server.h). No protos, no
# LibTorch.
add_project_library(hanabi_http
  SOURCES http_server.cc page_token.cc
  DEPS hanabi_rpc absl::status absl::statusor absl::strings absl::synchronization absl::time
       spdlog::spdlog)
# Private: httplib's defines and OpenSSL's headers stay out of the servers (http_server.h hides
# them).
target_link_libraries(hanabi_http PRIVATE PkgConfig::httplib)
