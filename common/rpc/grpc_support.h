// What every gRPC client and service here shares beyond channels and credentials
// (common/grpc_security.h): absl::Status and grpc::Status both ways, which failures are worth
// retrying, and the wait for a service that is not up yet. The two Status kinds share the
// canonical codes, so a code keeps its meaning across a call: INVALID_ARGUMENT for bad input,
// FAILED_PRECONDITION for a mismatched configuration, UNAVAILABLE for "retry later", CANCELLED
// on shutdown.
#ifndef HANABI_SAD_COMMON_RPC_GRPC_SUPPORT_H_
#define HANABI_SAD_COMMON_RPC_GRPC_SUPPORT_H_

#include <atomic>
#include <chrono>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "absl/time/clock.h"
#include "common/rpc/grpc_security.h"
#include "grpcpp/grpcpp.h"
#include "spdlog/spdlog.h"

namespace hanabi {

inline grpc::Status ToGrpcStatus(const absl::Status& s) {
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

// The status of a call to `call`, with its code, and its message after "`call`: ".
inline absl::Status FromGrpcStatus(const grpc::Status& s, absl::string_view call) {
  if (s.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(s.error_code()),
                      absl::StrCat(call, ": ", s.error_message()));
}

// Whether a failed call may succeed when made again later: the service is unreachable or
// restarting (UNAVAILABLE, CANCELLED, ABORTED) or slow (DEADLINE_EXCEEDED). Anything else says
// what is wrong with the call or the caller, and retrying cannot mend it.
inline bool IsRetryable(const absl::Status& s) {
  return absl::IsUnavailable(s) || absl::IsDeadlineExceeded(s) || absl::IsCancelled(s) ||
         absl::IsAborted(s);
}

// Makes the call `call(context)` (each with a 2 s deadline) every 500 ms until it succeeds or
// `stop` is set, logging every 10 s that it waits for `what` ("the replay server at HOST:PORT")
// and why. A permanent refusal (IsPermanentRefusal: a refused token) ends the wait with that
// status, as retrying cannot mend it; CANCELLED when stopped.
template <typename Call>
grpc::Status WaitForService(const std::string& what, const std::atomic<bool>& stop, Call call) {
  absl::Time next_note = absl::Now();
  while (!stop) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    const grpc::Status status = call(context);
    if (status.ok() || IsPermanentRefusal(status)) return status;
    if (absl::Now() >= next_note) {
      spdlog::info("waiting for {} ({})", what, status.error_message());
      next_note = absl::Now() + absl::Seconds(10);
    }
    absl::SleepFor(absl::Milliseconds(500));
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "stopped");
}

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_RPC_GRPC_SUPPORT_H_
