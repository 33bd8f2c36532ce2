// What every service's and client's main shares: the --secrets and --insecure flags
// (common/grpc_security.h) and the shutdown signals.
#ifndef HANABI_SAD_COMMON_RPC_SECURITY_FLAGS_H_
#define HANABI_SAD_COMMON_RPC_SECURITY_FLAGS_H_

#include <atomic>

#include "absl/status/statusor.h"
#include "common/rpc/grpc_security.h"

namespace hanabi {

// The Security the flags describe; NOT_FOUND when --secrets names no directory.
absl::StatusOr<Security> SecurityFromFlags();

// Installs handlers for SIGTERM and SIGINT that only set the flag returned (a lock-free
// atomic), which a main passes on as its services' stop.
const std::atomic<bool>& StopOnSignals();

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_RPC_SECURITY_FLAGS_H_
