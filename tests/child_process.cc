#include "tests/child_process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "tests/poll_until.h"

namespace hanabi::test_support {

absl::StatusOr<ChildProcess> ChildProcess::Start(const std::vector<std::string>& argv,
                                                 const std::string& log_path) {
  const int log = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (log < 0) return absl::InternalError(absl::StrCat("cannot open ", log_path));
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(log);
    return absl::InternalError("fork failed");
  }
  if (pid == 0) {
    ::dup2(log, STDOUT_FILENO);
    ::dup2(log, STDERR_FILENO);
    ::execv(args[0], args.data());
    ::_exit(127);
  }
  ::close(log);
  return ChildProcess(pid);
}

ChildProcess::ChildProcess(ChildProcess&& other) noexcept : pid_(other.pid_) { other.pid_ = -1; }

ChildProcess::~ChildProcess() {
  if (pid_ > 0) {
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
  }
}

void ChildProcess::Signal(int signal) const {
  if (pid_ > 0) ::kill(pid_, signal);
}

absl::StatusOr<int> ChildProcess::Wait(absl::Duration timeout) {
  if (pid_ <= 0) return absl::FailedPreconditionError("not running");
  int code = -1;
  const bool exited = PollUntil(timeout, [&] {
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) != pid_) return false;
    code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    return true;
  });
  if (!exited) return absl::DeadlineExceededError("child still running");
  pid_ = -1;
  return code;
}

absl::StatusOr<std::string> WaitForFile(const std::string& path, absl::Duration timeout) {
  std::string contents;
  const bool found = PollUntil(timeout, [&] {
    std::ifstream in(path);
    std::stringstream text;
    text << in.rdbuf();
    contents = text.str();
    return in && !contents.empty();
  });
  if (found) return contents;
  return absl::DeadlineExceededError(
      absl::StrCat("no ", path, " after ", absl::FormatDuration(timeout)));
}

absl::StatusOr<int> WaitForPort(const std::string& path, absl::Duration timeout) {
  ASSIGN_OR_RETURN(auto text, WaitForFile(path, timeout));
  int port = 0;
  if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(text), &port) || port <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(path, " does not hold a port: ", text));
  }
  return port;
}

std::string ServiceChild::address() const { return absl::StrCat("127.0.0.1:", port); }

absl::StatusOr<ServiceChild> StartService(std::vector<std::string> argv, const std::string& dir,
                                          const std::string& name, absl::Duration timeout) {
  const std::string port_file = absl::StrCat(dir, "/", name, ".port");
  std::error_code ignored;
  std::filesystem::create_directories(dir, ignored);
  std::filesystem::remove(port_file, ignored);
  argv.push_back("--port_file=" + port_file);
  const std::string log = absl::StrCat(dir, "/", name, ".log");
  ASSIGN_OR_RETURN(ChildProcess process, ChildProcess::Start(argv, log));
  absl::StatusOr<int> port = WaitForPort(port_file, timeout);
  if (!port.ok()) {
    return absl::Status(
        port.status().code(),
        absl::StrCat(name, " did not start (", port.status().message(), "); see ", log));
  }
  return ServiceChild{std::move(process), *port};
}

}  // namespace hanabi::test_support
