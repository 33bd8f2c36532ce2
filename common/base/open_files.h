// The process's open-file limit. Every connection a service holds (a gRPC channel, an HTTP
// client, an idle one included) takes a file descriptor, and so does every file it opens: a
// soft limit of 1,024 (the usual default) is what a crowd of idle connections exhausts first,
// and then a checkpoint cannot open its file. The services raise it to the hard limit at start.
#ifndef HANABI_SAD_COMMON_BASE_OPEN_FILES_H_
#define HANABI_SAD_COMMON_BASE_OPEN_FILES_H_

#include <sys/resource.h>

#include <cstdint>

namespace hanabi {

// The soft limit now (0 when it cannot be read; RLIM_INFINITY reads as a very large number).
inline int64_t OpenFileLimit() {
  struct rlimit limit;
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0) return 0;
  return limit.rlim_cur == RLIM_INFINITY ? INT64_MAX : static_cast<int64_t>(limit.rlim_cur);
}

// Raises the soft limit to the hard limit; returns the soft limit after (unchanged when the
// hard limit is no higher or the call fails).
inline int64_t RaiseOpenFileLimit() {
  struct rlimit limit;
  if (getrlimit(RLIMIT_NOFILE, &limit) == 0 && limit.rlim_cur < limit.rlim_max) {
    limit.rlim_cur = limit.rlim_max;
    (void)setrlimit(RLIMIT_NOFILE, &limit);
  }
  return OpenFileLimit();
}

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_BASE_OPEN_FILES_H_
