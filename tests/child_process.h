// Test fixture: a real executable run as a child process, always stopped by the destructor
// (SIGKILL if it is still running), with its output in a log file.
#ifndef HANABI_SAD_TESTS_CHILD_PROCESS_H_
#define HANABI_SAD_TESTS_CHILD_PROCESS_H_

#include <sys/types.h>

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"

namespace hanabi::test_support {

class ChildProcess {
 public:
  // Starts `argv[0]` with the arguments, stdout and stderr appended to `log_path`.
  static absl::StatusOr<ChildProcess> Start(const std::vector<std::string>& argv,
                                            const std::string& log_path);
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&&) = delete;
  ~ChildProcess();

  void Signal(int signal) const;
  // The exit code once it exits (128 + n when killed by signal n); DEADLINE_EXCEEDED if it
  // is still running after `timeout`.
  absl::StatusOr<int> Wait(absl::Duration timeout);
  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }

 private:
  explicit ChildProcess(pid_t pid) : pid_(pid) {}
  pid_t pid_ = -1;
};

// Waits until `path` exists and is non-empty; returns its contents, or DEADLINE_EXCEEDED.
absl::StatusOr<std::string> WaitForFile(const std::string& path, absl::Duration timeout);

// Waits for a service's port file (common/port_file.h) and returns the port.
absl::StatusOr<int> WaitForPort(const std::string& path, absl::Duration timeout);

// A service run as a child on a free port of 127.0.0.1, once it listens.
struct ServiceChild {
  ChildProcess process;
  int port = 0;
  std::string address() const;  // "127.0.0.1:PORT"
};

// Starts `argv` (a service's executable and its flags, --listen or its config's address at
// port 0) with --port_file=DIR/NAME.port (removed first) and its output in DIR/NAME.log, and
// waits up to `timeout` for the port; DIR is made when missing. The wait's error names the log.
absl::StatusOr<ServiceChild> StartService(std::vector<std::string> argv, const std::string& dir,
                                          const std::string& name, absl::Duration timeout);

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_CHILD_PROCESS_H_
