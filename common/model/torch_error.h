// What LibTorch throws, as a status. LibTorch throws c10::Error, and other std::exceptions
// too (a float conversion that would overflow throws std::runtime_error: "value cannot be
// converted to type float without overflow"), so where it is called, catch std::exception.
#ifndef HANABI_SAD_COMMON_MODEL_TORCH_ERROR_H_
#define HANABI_SAD_COMMON_MODEL_TORCH_ERROR_H_

#include <exception>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "c10/util/Exception.h"

namespace hanabi {

// The exception's message, without the C++ backtrace a c10::Error appends.
inline std::string TorchErrorMessage(const std::exception& e) {
  const auto* torch_error = dynamic_cast<const c10::Error*>(&e);
  return torch_error != nullptr ? torch_error->what_without_backtrace() : e.what();
}

// As INTERNAL "`context`: message".
inline absl::Status TorchError(absl::string_view context, const std::exception& e) {
  return absl::InternalError(absl::StrCat(context, ": ", TorchErrorMessage(e)));
}

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_TORCH_ERROR_H_
