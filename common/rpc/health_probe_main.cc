// health_probe: asks a service's standard gRPC health service (grpc.health.v1.Health/Check)
// whether it is serving, over TLS when given --secrets: an exec probe for Kubernetes, whose
// own gRPC probes cannot speak TLS. Exit 0: SERVING; 1: anything else, with the reason.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/synchronization/notification.h"
#include "common/rpc/security_flags.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"

ABSL_FLAG(std::string, address, "", "The service's HOST:PORT (required).");
ABSL_FLAG(int, timeout_s, 5, "Seconds to wait for the answer.");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Exits 0 when the gRPC service at --address reports SERVING on grpc.health.v1.Health.\n"
      "  health_probe --address HOST:PORT [--secrets DIR] [--timeout_s N]\n"
      "With --secrets it verifies the server against DIR/ca.pem and sends DIR/viewer.token.");
  absl::ParseCommandLine(argc, argv);
  const std::string address = absl::GetFlag(FLAGS_address);
  if (address.empty()) {
    std::fprintf(stderr, "health_probe: --address HOST:PORT is required\n");
    return 2;
  }
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) {
    std::fprintf(stderr, "health_probe: %s\n", std::string(security.status().message()).c_str());
    return 2;
  }
  auto channel = hanabi::OpenChannel(address, *security, hanabi::Role::kViewer, 1 << 20);
  if (!channel.ok()) {
    std::fprintf(stderr, "health_probe: %s\n", std::string(channel.status().message()).c_str());
    return 2;
  }
  // HealthCheckRequest{service: ""} is the empty message; a SERVING HealthCheckResponse is
  // field 1 (status) = 1: the bytes 0x08 0x01. Generic bytes spare a copy of health.proto.
  grpc::GenericStub stub(*channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(absl::GetFlag(FLAGS_timeout_s)));
  grpc::Slice empty(std::string{});
  grpc::ByteBuffer request(&empty, 1), response;
  grpc::Status status;
  absl::Notification done;
  stub.UnaryCall(&context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request, &response,
                 [&](grpc::Status s) {
                   status = std::move(s);
                   done.Notify();
                 });
  done.WaitForNotification();
  if (!status.ok()) {
    std::fprintf(stderr, "health_probe: %s: %s\n", address.c_str(), status.error_message().c_str());
    return 1;
  }
  std::vector<grpc::Slice> slices;
  (void)response.Dump(&slices);
  std::string bytes;
  for (const grpc::Slice& s : slices) {
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  if (bytes != std::string("\x08\x01", 2)) {
    std::fprintf(stderr, "health_probe: %s is not serving\n", address.c_str());
    return 1;
  }
  std::printf("%s: SERVING\n", address.c_str());
  return 0;
}
