// Early returns on an error Status, so that a sequence of fallible steps reads as the steps.
//
//   RETURN_IF_ERROR(options.Validate());
//   ASSIGN_OR_RETURN(auto net, CreateR2d2Net(net_options));
//   ASSIGN_OR_RETURN(config_, LoadRunConfig(path));
//
// RETURN_IF_ERROR(expr): `expr` is an absl::Status; when it is not OK the enclosing function
// returns it (as its absl::Status or absl::StatusOr<T>).
// ASSIGN_OR_RETURN(lhs, expr): `expr` is an absl::StatusOr<T>; when it is not OK the enclosing
// function returns its Status, else its value is moved into `lhs`, a declaration or an existing
// variable. It expands to several statements: use it as a statement of its own, not as the
// body of an unbraced `if`.
#ifndef HANABI_SAD_COMMON_BASE_STATUS_MACROS_H_
#define HANABI_SAD_COMMON_BASE_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define RETURN_IF_ERROR(expr)                                           \
  do {                                                                  \
    if (::absl::Status hanabi_status_ = (expr); !hanabi_status_.ok()) { \
      return hanabi_status_;                                            \
    }                                                                   \
  } while (false)

#define HANABI_STATUS_MACROS_CONCAT_INNER(a, b) a##b
#define HANABI_STATUS_MACROS_CONCAT(a, b) HANABI_STATUS_MACROS_CONCAT_INNER(a, b)

#define ASSIGN_OR_RETURN(lhs, expr) \
  HANABI_ASSIGN_OR_RETURN_IMPL(HANABI_STATUS_MACROS_CONCAT(hanabi_status_or_, __LINE__), lhs, expr)

#define HANABI_ASSIGN_OR_RETURN_IMPL(status_or, lhs, expr)   \
  auto status_or = (expr);                                   \
  if (!status_or.ok()) return std::move(status_or).status(); \
  lhs = *std::move(status_or)

#endif  // HANABI_SAD_COMMON_BASE_STATUS_MACROS_H_
