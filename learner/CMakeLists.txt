# The learner: the loss, training batches from sampled episodes, the trainer.
add_project_library(hanabi_learner
  SOURCES td_loss.cc training_batch.cc trainer.cc
  DEPS hanabi_r2d2_net hanabi_replay torch absl::status absl::statusor absl::strings)

add_project_test(td_loss_test
  SOURCES td_loss_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_test(trainer_test
  SOURCES trainer_test.cc
  DEPS hanabi_learner
  LABELS unit)
