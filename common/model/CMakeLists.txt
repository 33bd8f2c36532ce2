# The model the actor and the learner share: the paper's recurrent Q-network (LibTorch,
# r2d2_net.h), the network a run config describes (net_options.h), its weights on the wire and
# the pull of them from the learner (model_weights.h), replay priorities with the reference's
# float constants (priority.h), K games stepped in lockstep by one policy (game_group.h) and
# greedy evaluation (evaluation.h), PyTorch state-dict files (state_dict_file.h). Depends on LibTorch, the wire and the gRPC toolkit.
# What LibTorch throws, as a status (torch_error.h): apart, so that libraries that use LibTorch
# without the model (the training batch) catch it the same way.
add_project_interface_library(hanabi_torch_error
  HEADERS torch_error.h
  DEPS torch absl::status absl::strings)

add_project_library(hanabi_model
  SOURCES r2d2_net.cc net_options.cc model_weights.cc priority.cc game_group.cc evaluation.cc
          state_dict_file.cc
  DEPS hanabi_torch_error hanabi_wire hanabi_rpc hanabi_proto torch absl::span absl::status
       absl::statusor absl::strings)

add_project_test(r2d2_net_test
  SOURCES r2d2_net_test.cc
  DEPS hanabi_model
  LABELS unit)

add_project_test(model_weights_test
  SOURCES model_weights_test.cc
  DEPS hanabi_model
  LABELS unit)

add_project_test(priority_test
  SOURCES priority_test.cc
  DEPS hanabi_model
  LABELS unit)

add_project_test(game_group_test
  SOURCES game_group_test.cc evaluation_test.cc
  DEPS hanabi_model
  LABELS unit)

add_project_executable(r2d2_net_benchmark
  SOURCES r2d2_net_benchmark.cc
  DEPS hanabi_model benchmark::benchmark)
