// What a service does with an exception nothing caught. The code returns absl::Status and
// catches what its libraries throw where it calls them (LibTorch: common/model/r2d2_net.h's
// TorchErrorMessage); an exception that still escapes is a bug. `RunCatchingExceptions` makes
// it a clear last line and exit status 1 instead of std::terminate's abort and core: on the
// main thread by catching it, on any other thread by a terminate handler that prints what was
// thrown before the process ends.
#ifndef HANABI_SAD_COMMON_BASE_UNCAUGHT_H_
#define HANABI_SAD_COMMON_BASE_UNCAUGHT_H_

#include <cstdio>
#include <cstdlib>
#include <exception>

namespace hanabi {

namespace uncaught_internal {

inline const char*& ProgramName() {
  static const char* name = "hanabi";
  return name;
}

inline void Report(const char* what) {
  std::fprintf(stderr, "%s: internal error (a bug; please report it): uncaught exception: %s\n",
               ProgramName(), what);
  std::fflush(stderr);
}

[[noreturn]] inline void OnTerminate() {
  const char* what = "unknown (not a std::exception)";
  if (std::exception_ptr e = std::current_exception()) {
    try {
      std::rethrow_exception(e);
    } catch (const std::exception& ex) {
      Report(ex.what());
      std::_Exit(1);
    } catch (...) {
    }
  } else {
    what = "std::terminate called without an exception";
  }
  Report(what);
  std::_Exit(1);
}

}  // namespace uncaught_internal

// Runs `main_body(argc, argv)` and returns its exit status; an exception it lets out, or one
// that escapes another thread, is printed with `program`'s name and ends the process with 1.
template <typename Body>
int RunCatchingExceptions(const char* program, Body&& main_body, int argc, char** argv) {
  uncaught_internal::ProgramName() = program;
  std::set_terminate(uncaught_internal::OnTerminate);
  try {
    return main_body(argc, argv);
  } catch (const std::exception& e) {
    uncaught_internal::Report(e.what());
  } catch (...) {
    uncaught_internal::Report("unknown (not a std::exception)");
  }
  return 1;
}

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_BASE_UNCAUGHT_H_
