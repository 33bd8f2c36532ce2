#include "common/rpc/security_flags.h"

#include <string>

#include "absl/flags/flag.h"

ABSL_FLAG(std::string, secrets, "",
          "Directory of TLS certificates and tokens (deploy/make_certs.sh DIR makes one): "
          "servers serve TLS and check tokens, clients verify the CA and send their token. "
          "Without it a service listens on loopback addresses only.");
ABSL_FLAG(bool, insecure, false,
          "Allow listening on a non-loopback address without --secrets: anyone who reaches the "
          "port can use the service. Only for networks you trust.");

namespace hanabi {

absl::StatusOr<Security> SecurityFromFlags() {
  return Security::Create(absl::GetFlag(FLAGS_secrets), absl::GetFlag(FLAGS_insecure));
}

}  // namespace hanabi
