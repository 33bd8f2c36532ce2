// The mains' shutdown signals: SIGTERM and SIGINT set a flag, and nothing else.
#ifndef HANABI_SAD_COMMON_RPC_SHUTDOWN_SIGNALS_H_
#define HANABI_SAD_COMMON_RPC_SHUTDOWN_SIGNALS_H_

#include <atomic>

namespace hanabi {

// Installs handlers for SIGTERM and SIGINT that only set the flag returned (a lock-free
// atomic), which a main passes on as its services' stop.
const std::atomic<bool>& StopOnSignals();

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_RPC_SHUTDOWN_SIGNALS_H_
