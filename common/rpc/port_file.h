// The port handshake of services started on port 0: the service writes the port it bound to a
// file (atomically, so a reader never sees half of it); a launcher or test waits for it.
#ifndef HANABI_SAD_COMMON_RPC_PORT_FILE_H_
#define HANABI_SAD_COMMON_RPC_PORT_FILE_H_

#include <string>

#include "absl/status/status.h"

namespace hanabi {

// Writes "PORT\n" to `path` through a temporary file and a rename. INTERNAL when it cannot.
absl::Status WritePortFile(const std::string& path, int port);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_RPC_PORT_FILE_H_
