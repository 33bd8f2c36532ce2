# The learner: the loss, training batches from sampled episodes, the trainer, the service.
add_project_library(hanabi_learner
  SOURCES td_loss.cc training_batch.cc trainer.cc checkpoints.cc learner_service.cc learner.cc
  DEPS hanabi_r2d2_net hanabi_model_weights hanabi_replay torch absl::status absl::statusor
       absl::strings absl::synchronization absl::time spdlog::spdlog)

add_project_test(td_loss_test
  SOURCES td_loss_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_test(trainer_test
  SOURCES trainer_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_test(learner_service_test
  SOURCES learner_service_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_executable(learner
  SOURCES learner_main.cc
  DEPS hanabi_learner absl::flags absl::flags_parse absl::flags_usage)

add_project_test(checkpoints_test
  SOURCES checkpoints_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_executable(learner_bench
  SOURCES learner_bench_main.cc
  DEPS hanabi_learner hanabi_test_support absl::flags absl::flags_parse absl::flags_usage)
add_dependencies(learner_bench replay_server)
