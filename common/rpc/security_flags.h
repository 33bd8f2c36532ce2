// What every service's and client's main shares: the --secrets and --insecure flags
// (common/rpc/grpc_security.h).
#ifndef HANABI_SAD_COMMON_RPC_SECURITY_FLAGS_H_
#define HANABI_SAD_COMMON_RPC_SECURITY_FLAGS_H_

#include "absl/status/statusor.h"
#include "common/rpc/grpc_security.h"

namespace hanabi {

// The Security the flags describe; NOT_FOUND when --secrets names no directory.
absl::StatusOr<Security> SecurityFromFlags();

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_RPC_SECURITY_FLAGS_H_
