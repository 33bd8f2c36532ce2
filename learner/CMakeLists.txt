# The learner. So far: the training loss.
add_project_library(hanabi_learner
  SOURCES td_loss.cc
  DEPS torch absl::status absl::statusor absl::strings)

add_project_test(td_loss_test
  SOURCES td_loss_test.cc
  DEPS hanabi_learner
  LABELS unit)
