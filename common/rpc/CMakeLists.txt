# The gRPC toolkit every service and client uses: TLS and bearer tokens from one secrets
# directory (deploy/make_certs.sh), the --secrets / --insecure flags of the executables, client
# channels with the run's limits (grpc_security.h); Status both ways, which failures to retry,
# the wait for a service (grpc_support.h); host:port addresses (host_port.h); the port file a
# service writes once it listens; the mains' shutdown signals (shutdown_signals.h). Depends on gRPC, Abseil and spdlog; knows none of our protos.
add_project_library(hanabi_rpc
  SOURCES grpc_security.cc security_flags.cc shutdown_signals.cc host_port.cc port_file.cc
  HEADERS grpc_support.h
  DEPS hanabi_base gRPC::grpc++ absl::status absl::statusor absl::strings absl::flags absl::time
       spdlog::spdlog)

# Integration: it runs deploy/make_certs.sh (openssl) for its certificates.
add_project_test(grpc_security_test
  SOURCES grpc_security_test.cc
  DEPS hanabi_rpc hanabi_proto GTest::gmock
  LABELS integration)
target_compile_definitions(grpc_security_test PRIVATE HANABI_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# An exec health probe over TLS (Kubernetes' own gRPC probes cannot speak TLS).
add_project_executable(health_probe
  SOURCES health_probe_main.cc
  DEPS hanabi_rpc absl::flags_parse absl::flags_usage)

add_project_test(host_port_test
  SOURCES host_port_test.cc
  DEPS hanabi_rpc GTest::gmock
  LABELS unit)
