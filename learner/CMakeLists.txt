# The learner's status for monitoring (JSON and Prometheus text, served over HTTP) and its metrics
# files (JSON lines and a TensorBoard event file). No LibTorch.
add_project_library(hanabi_learner_status
  SOURCES status_format.cc status_http.cc dashboard_page.cc tfrecord.cc metrics_writer.cc
  DEPS hanabi_base hanabi_proto hanabi_rpc hanabi_http absl::flat_hash_map absl::flat_hash_set
       absl::status absl::statusor absl::strings absl::synchronization absl::time spdlog::spdlog
       nlohmann_json::nlohmann_json)

# Sampled episodes (wire form) made into the tensors of one training step; its own library so
# the episode fuzzer (tests/fuzz) links only this of the learner.
add_project_library(hanabi_training_batch
  SOURCES training_batch.cc importance_weights.cc
  DEPS hanabi_engine hanabi_wire hanabi_torch_error torch absl::status absl::statusor
       absl::strings)

add_project_test(importance_weights_test
  SOURCES importance_weights_test.cc
  DEPS hanabi_training_batch
  LABELS unit)

# The learner: the loss, the trainer, checkpoints, the service.
add_project_library(hanabi_learner
  SOURCES td_loss.cc trainer.cc checkpoints.cc learner_service.cc training_pipeline.cc learner.cc
          periodic_evaluator.cc
  HEADERS blocking_queue.h
  DEPS hanabi_base hanabi_files hanabi_training_batch hanabi_model hanabi_learner_status
       hanabi_rpc torch absl::status absl::statusor absl::strings absl::synchronization absl::time
       spdlog::spdlog)

add_project_test(training_pipeline_test
  SOURCES training_pipeline_test.cc
  DEPS hanabi_learner hanabi_test_support GTest::gmock
  LABELS unit)

add_project_test(blocking_queue_test
  SOURCES blocking_queue_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_test(td_loss_test
  SOURCES td_loss_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_test(trainer_test
  SOURCES trainer_test.cc
  DEPS hanabi_learner hanabi_test_support
  LABELS unit)

add_project_test(learner_service_test
  SOURCES learner_service_test.cc
  DEPS hanabi_learner hanabi_test_support GTest::gmock
  LABELS unit)

add_project_executable(learner
  SOURCES learner_main.cc
  DEPS hanabi_learner absl::flags absl::flags_parse absl::flags_usage)

add_project_test(checkpoints_test
  SOURCES checkpoints_test.cc
  DEPS hanabi_learner hanabi_test_support hanabi_crashing_file_system
  LABELS unit)

add_project_test(status_format_test
  SOURCES status_format_test.cc
  DEPS hanabi_learner_status
  LABELS unit)

add_project_test(status_http_test
  SOURCES status_http_test.cc
  DEPS hanabi_learner_status hanabi_test_support PkgConfig::httplib
  LABELS unit)

add_project_test(tfrecord_test
  SOURCES tfrecord_test.cc
  DEPS hanabi_learner_status
  LABELS unit)

add_project_test(metrics_writer_test
  SOURCES metrics_writer_test.cc
  DEPS hanabi_learner_status
  LABELS unit)

# The evaluate command's agents, game export and report; evaluate_main.cc maps flags to it.
add_project_library(hanabi_evaluate_tool
  SOURCES evaluate_tool.cc cross_play.cc
  DEPS hanabi_learner hanabi_model hanabi_export absl::str_format absl::synchronization)

add_project_test(evaluate_tool_test
  SOURCES evaluate_tool_test.cc
  DEPS hanabi_evaluate_tool
  LABELS unit)

add_project_executable(evaluate
  SOURCES evaluate_main.cc
  DEPS hanabi_evaluate_tool hanabi_rpc absl::flags absl::flags_parse absl::flags_usage)

add_project_test(periodic_evaluator_test
  SOURCES periodic_evaluator_test.cc
  DEPS hanabi_learner
  LABELS unit)

add_project_executable(training_batch_benchmark
  SOURCES training_batch_benchmark.cc
  DEPS hanabi_learner hanabi_test_support benchmark::benchmark)

# The reference SAD code's agents (*.pthw) and this project's checkpoints, both ways.
add_project_library(hanabi_reference_agents
  SOURCES reference_agents.cc
  DEPS hanabi_learner hanabi_model hanabi_wire torch absl::status absl::statusor absl::strings)

add_project_executable(import_reference
  SOURCES import_reference_main.cc
  DEPS hanabi_reference_agents absl::flags absl::flags_parse absl::flags_usage)

add_project_executable(export_reference
  SOURCES export_reference_main.cc
  DEPS hanabi_reference_agents absl::flags absl::flags_parse absl::flags_usage)
