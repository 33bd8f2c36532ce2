// What a process costs, as the benches and the tests that watch memory read it.
#ifndef HANABI_SAD_TESTS_PROCESS_FIGURES_H_
#define HANABI_SAD_TESTS_PROCESS_FIGURES_H_

#include <sys/types.h>

#include <cstdint>

namespace hanabi::test_support {

// Resident memory of process `pid` in bytes (VmRSS of /proc/PID/status), -1 when unreadable.
int64_t ResidentBytes(pid_t pid);

// The most resident memory process `pid` has had, in bytes (VmHWM), -1 when unreadable.
int64_t PeakResidentBytes(pid_t pid);

// CPU seconds this process has used, user and system, all threads.
double ProcessCpuSeconds();

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_PROCESS_FIGURES_H_
