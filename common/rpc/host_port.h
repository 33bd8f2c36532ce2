// Network addresses as the services' flags and config give them: "host:port", with an IPv6
// host in brackets ("[::1]:7100"). Parsed here only, for every service and client.
#ifndef HANABI_SAD_COMMON_RPC_HOST_PORT_H_
#define HANABI_SAD_COMMON_RPC_HOST_PORT_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace hanabi {

struct HostPort {
  std::string host;  // without an IPv6 address's brackets
  int port = 0;
};

// Splits "host:port": the host non-empty (an IPv6 one in brackets), the port decimal in
// 0..65535 (0: the system picks a free one). Errors: INVALID_ARGUMENT naming the address.
absl::StatusOr<HostPort> ParseHostPort(absl::string_view address);

// The host as a URL or a gRPC target writes it: an IPv6 address in brackets.
std::string UrlHost(absl::string_view host);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_RPC_HOST_PORT_H_
