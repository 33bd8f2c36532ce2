# The project's messages and services: one library of generated code, included as
# "proto/foo.pb.h" and "proto/foo.grpc.pb.h".
set(PROTO_FILES tensor.proto episode.proto run_config.proto replay_service.proto
                learner_service.proto tensorboard_event.proto)
set(GRPC_PROTO_FILES replay_service.proto learner_service.proto)
set(GEN_ROOT "${CMAKE_BINARY_DIR}/gen")
file(MAKE_DIRECTORY "${GEN_ROOT}/proto")

set(GEN_SOURCES)
foreach(proto ${PROTO_FILES})
  get_filename_component(name ${proto} NAME_WE)
  set(outputs "${GEN_ROOT}/proto/${name}.pb.cc" "${GEN_ROOT}/proto/${name}.pb.h")
  set(args --cpp_out=${GEN_ROOT})
  if(proto IN_LIST GRPC_PROTO_FILES)
    list(APPEND outputs "${GEN_ROOT}/proto/${name}.grpc.pb.cc" "${GEN_ROOT}/proto/${name}.grpc.pb.h")
    list(APPEND args --grpc_out=${GEN_ROOT}
         --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>)
  endif()
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND protobuf::protoc ARGS ${args} -I ${PROJECT_SOURCE_DIR} proto/${proto}
    DEPENDS ${proto} protobuf::protoc gRPC::grpc_cpp_plugin
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    COMMENT "protoc ${proto}")
  list(APPEND GEN_SOURCES ${outputs})
endforeach()

add_library(hanabi_proto STATIC ${GEN_SOURCES})
target_include_directories(hanabi_proto PUBLIC "${GEN_ROOT}")
target_link_libraries(hanabi_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
