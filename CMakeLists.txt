cmake_minimum_required(VERSION 3.25)

# ccache makes rebuilds much faster; use it when it is installed.
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}" CACHE STRING "")
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}" CACHE STRING "")
endif()

project(hanabi_sad LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
# compile_commands.json: what deploy/thread_safety.sh runs clang over.
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Where the shared conformance traces live (../shared beside the checkout by default).
set(HANABI_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH
    "Directory holding conformance/traces (the project's shared/ folder)")

# Every dependency of the design, found once here so later components only add targets.
# All come from Debian 12's packages (see deploy/setup.sh).
find_package(absl CONFIG REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(GTest CONFIG REQUIRED)
find_package(benchmark CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(OpenSSL REQUIRED)
# Debian's libcpp-httplib-dev is a compiled library with a pkg-config file and no CMake config.
# Its Cflags carry the CPPHTTPLIB_*_SUPPORT defines the library was built with; code that
# includes httplib.h must see the same ones, so it is used only through this target. Only tests
# use it now, as an HTTP client: the servers are common/http's own.
find_package(PkgConfig REQUIRED)
pkg_check_modules(httplib REQUIRED IMPORTED_TARGET cpp-httplib)
# LibTorch: Debian's CPU build by default. For a CUDA build point CMAKE_PREFIX_PATH at a CUDA
# LibTorch, e.g. -DCMAKE_PREFIX_PATH="$(python3 -c 'import torch.utils; print(torch.utils.cmake_prefix_path)')".
find_package(Torch CONFIG REQUIRED)

include(cmake/project_helpers.cmake)

# A libFuzzer build (deploy/fuzz.sh, in build-fuzz/): clang, every source compiled with
# coverage for libFuzzer and with AddressSanitizer and UndefinedBehaviorSanitizer, and the
# replay files' checksums not checked (replay_server/storage/byte_io.h). Only the fuzz targets
# (tests/fuzz, target `fuzzers`) are built and run in it. vptr checks are off: LibTorch and
# protobuf are GCC-built without them.
option(HANABI_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only)" OFF)
if(HANABI_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "HANABI_FUZZ needs clang (CMAKE_CXX_COMPILER=clang++); deploy/fuzz.sh sets it")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize=vptr
                      -fno-sanitize-recover=undefined)
  add_compile_definitions(FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION)
  add_link_options(-fsanitize=address,undefined -fno-sanitize=vptr)
endif()

# AddressSanitizer and UndefinedBehaviorSanitizer (deploy/sanitize.sh, in build-sanitize/, GCC):
# the unit tests labelled `sanitize` (the engine's and the replay server's) run under them.
option(HANABI_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
if(HANABI_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr
                      -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined -fno-sanitize=vptr)
endif()

enable_testing()

add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(replay_server)
add_subdirectory(learner)
add_subdirectory(actor)
add_subdirectory(play)
add_subdirectory(bench)
add_subdirectory(tests)

# The boundaries between libraries, checked at every configure (cmake/project_helpers.cmake;
# common/CMakeLists.txt lists what each shared library holds). The engine is Abseil only; the
# wire (run config, episode format) and the replay's storage need neither LibTorch nor the
# learner; no service's folder links another service's library (the learner and the actor
# reach the replay server only over gRPC; a test that needs two services lives in tests/); the
# benches are thin mains, and no production library links them or the test fixtures. And no
# file includes a header of a library its target does not link. tests/cmake/boundaries_test.sh
# checks that these checks fail where they should.
set(HANABI_PRODUCTION_LIBRARIES hanabi_base hanabi_files hanabi_engine hanabi_export hanabi_rpc hanabi_http
    hanabi_wire hanabi_model hanabi_replay_storage hanabi_replay_service hanabi_learner_status
    hanabi_training_batch hanabi_learner hanabi_evaluate_tool hanabi_reference_agents
    hanabi_episode_sender hanabi_actor hanabi_play)
foreach(library IN LISTS HANABI_PRODUCTION_LIBRARIES)
  project_forbid_links(${library} hanabi_test_support hanabi_data_files hanabi_delaying_proxy
                       hanabi_crashing_file_system hanabi_simulated_actor)
endforeach()
# common/'s libraries in their order (common/CMakeLists.txt): each may link only those before it.
set(HANABI_COMMON_LIBRARIES hanabi_base hanabi_files hanabi_engine hanabi_export hanabi_rpc hanabi_http
    hanabi_wire hanabi_model)
set(later ${HANABI_COMMON_LIBRARIES})
foreach(library IN LISTS HANABI_COMMON_LIBRARIES)
  list(POP_FRONT later)
  if(later)
    project_forbid_links(${library} ${later})
  endif()
endforeach()
project_forbid_links(hanabi_engine torch c10 gRPC::grpc++ gRPC::grpc protobuf::libprotobuf)
project_forbid_links(hanabi_files torch c10 gRPC::grpc++ gRPC::grpc protobuf::libprotobuf)
project_forbid_links(hanabi_rpc torch c10 hanabi_proto)
project_forbid_links(hanabi_http torch c10 hanabi_proto)
project_forbid_links(hanabi_wire torch c10 hanabi_replay_storage)
project_forbid_links(hanabi_replay_storage torch c10 hanabi_rpc hanabi_model)
project_forbid_links(hanabi_replay_service torch c10)
project_forbid_links(hanabi_episode_sender torch c10)
project_check_folders(SERVICES actor learner replay_server BENCH bench)
project_check_includes()
