# What every library of the project may use, Abseil only: status_macros.h (RETURN_IF_ERROR,
# ASSIGN_OR_RETURN), tokens.h (incarnations, secret tokens and their comparison), open_files.h
# (the open-file limit, raised at start), uncaught.h (an escaped exception as a clear error, not
# an abort). Header-only.
add_project_interface_library(hanabi_base
  HEADERS open_files.h status_macros.h tokens.h uncaught.h
  DEPS absl::status absl::statusor absl::strings)

add_project_test(status_macros_test
  SOURCES status_macros_test.cc
  DEPS hanabi_base
  LABELS unit)

add_project_test(tokens_test
  SOURCES tokens_test.cc
  DEPS hanabi_base
  LABELS unit)
