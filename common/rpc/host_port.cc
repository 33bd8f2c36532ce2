#include "common/rpc/host_port.h"

#include "absl/algorithm/container.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace hanabi {

absl::StatusOr<HostPort> ParseHostPort(absl::string_view address) {
  const absl::Status invalid = absl::InvalidArgumentError(
      absl::StrCat("\"", address, "\" is not host:port with a port in 0..65535"));
  const size_t colon = address.rfind(':');
  if (colon == absl::string_view::npos) return invalid;
  absl::string_view host = address.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  } else if (host.find_first_of("[]:") != absl::string_view::npos) {
    return invalid;  // IPv6 needs its brackets
  }
  const absl::string_view port_text = address.substr(colon + 1);
  int port = 0;
  if (host.empty() || port_text.empty() || port_text.size() > 5 ||
      !absl::c_all_of(port_text, absl::ascii_isdigit) || !absl::SimpleAtoi(port_text, &port) ||
      port > 65535) {
    return invalid;
  }
  return HostPort{std::string(host), port};
}

std::string UrlHost(absl::string_view host) {
  if (host.find(':') != absl::string_view::npos) return absl::StrCat("[", host, "]");
  return std::string(host);
}

}  // namespace hanabi
