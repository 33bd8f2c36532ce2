#include "common/rpc/shutdown_signals.h"

#include <csignal>

namespace hanabi {
namespace {

std::atomic<bool> g_stop{false};
static_assert(std::atomic<bool>::is_always_lock_free, "set from a signal handler");
void OnSignal(int) { g_stop = true; }

}  // namespace

const std::atomic<bool>& StopOnSignals() {
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
  return g_stop;
}

}  // namespace hanabi
