#!/usr/bin/env bash
# The build's boundary checks (cmake/project_helpers.cmake) fail where they should: a small
# project of the same folders (actor/, replay_server/, bench/, tests/) is configured clean, then
# once per kind of violation, and each must stop the configure step naming what was wrong.
#
#   tests/cmake/boundaries_test.sh REPO
set -euo pipefail
repo=${1:?usage: boundaries_test.sh REPO}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The fixture: VIOLATION picks one wrong link or file; none gives a clean project.
write_fixture() {
  local dir=$1
  mkdir -p "$dir"/{common,actor,replay_server/storage,bench,tests}
  cat >"$dir/CMakeLists.txt" <<CMAKE
cmake_minimum_required(VERSION 3.25)
project(boundaries_fixture LANGUAGES CXX)
include("$repo/cmake/project_helpers.cmake")
add_subdirectory(common)
add_subdirectory(replay_server)
add_subdirectory(actor)
add_subdirectory(bench)
add_subdirectory(tests)
project_forbid_links(fixture_common fixture_replay_storage)
project_check_folders(SERVICES actor replay_server BENCH bench)
project_check_includes()
CMAKE
  printf 'int Common() { return 1; }\n' >"$dir/common/common.cc"
  printf 'add_project_library(fixture_common SOURCES common.cc)\n' >"$dir/common/CMakeLists.txt"
  printf 'int Storage() { return 2; }\n' >"$dir/replay_server/storage/storage.cc"
  printf 'add_project_library(fixture_replay_storage SOURCES storage.cc DEPS fixture_common)\n' \
    >"$dir/replay_server/storage/CMakeLists.txt"
  printf 'int Service() { return 3; }\n' >"$dir/replay_server/service.cc"
  printf '%s\n' 'add_subdirectory(storage)' \
    'add_project_library(fixture_replay_service SOURCES service.cc DEPS fixture_replay_storage)' \
    >"$dir/replay_server/CMakeLists.txt"
  printf 'int Sender() { return 4; }\n' >"$dir/actor/sender.cc"
  printf 'int main() { return 0; }\n' >"$dir/actor/sender_test.cc"
  printf 'add_project_library(fixture_sender SOURCES sender.cc DEPS fixture_common)\n' \
    >"$dir/actor/CMakeLists.txt"
  printf 'int Delay() { return 5; }\n' >"$dir/bench/delay.cc"
  printf 'int main() { return 0; }\n' >"$dir/bench/replay_bench_main.cc"
  printf 'int Extra() { return 6; }\n' >"$dir/bench/extra.cc"
  printf '%s\n' 'add_project_library(fixture_delay SOURCES delay.cc)' \
    'add_project_executable(replay_bench SOURCES replay_bench_main.cc
       DEPS fixture_sender fixture_replay_service fixture_delay)' >"$dir/bench/CMakeLists.txt"
  printf 'int main() { return 0; }\n' >"$dir/tests/in_process_test.cc"
  printf '%s\n' 'add_project_executable(in_process_test SOURCES in_process_test.cc
       DEPS fixture_sender fixture_replay_service)' >"$dir/tests/CMakeLists.txt"
  case ${2:-} in
    service_links_service)  # the replay server's folder needs the actor's sender
      printf 'add_project_executable(replay_tool SOURCES tool_main.cc DEPS fixture_sender)\n' \
        >>"$dir/replay_server/CMakeLists.txt"
      printf 'int main() { return 0; }\n' >"$dir/replay_server/tool_main.cc" ;;
    service_links_service_through_a_library)  # via a library of tests/
      printf 'add_project_library(fixture_peer SOURCES peer.cc DEPS fixture_replay_service)\n' \
        >>"$dir/tests/CMakeLists.txt"
      printf 'int Peer() { return 7; }\n' >"$dir/tests/peer.cc"
      printf 'add_project_executable(sender_test SOURCES sender_test.cc DEPS fixture_peer)\n' \
        >>"$dir/actor/CMakeLists.txt" ;;
    bench_with_code)  # a bench executable with code of its own beside its main
      sed -i 's/SOURCES replay_bench_main.cc/SOURCES replay_bench_main.cc extra.cc/' \
        "$dir/bench/CMakeLists.txt" ;;
    production_links_bench)
      sed -i 's/DEPS fixture_replay_storage)/DEPS fixture_replay_storage fixture_delay)/' \
        "$dir/replay_server/CMakeLists.txt" ;;
    forbidden_link)
      sed -i 's/SOURCES common.cc)/SOURCES common.cc DEPS fixture_replay_storage)/' \
        "$dir/common/CMakeLists.txt" ;;
    include_unlinked)  # the sender includes the storage's header without linking it
      printf 'int Storage();\n' >"$dir/replay_server/storage/storage.h"
      printf '#include "replay_server/storage/storage.h"\nint Sender() { return Storage(); }\n' \
        >"$dir/actor/sender.cc" ;;
  esac
}

failures=0
configure() {  # configure VIOLATION EXPECTED_MESSAGE
  local dir=$work/${1:-clean}
  write_fixture "$dir" "$1"
  if cmake -S "$dir" -B "$dir/build" >"$dir/cmake.log" 2>&1; then
    if [[ -n $1 ]]; then
      echo "FAIL: $1: the configure step passed" >&2
      failures=$((failures + 1))
      return
    fi
  elif [[ -z $1 ]]; then
    echo "FAIL: the clean fixture does not configure:" >&2
    cat "$dir/cmake.log" >&2
    failures=$((failures + 1))
    return
  fi
  if [[ -n $1 ]] && ! tr -s ' \n' ' ' <"$dir/cmake.log" | grep -qF -- "$2"; then
    echo "FAIL: $1: the configure step failed without naming it ('$2'):" >&2
    cat "$dir/cmake.log" >&2
    failures=$((failures + 1))
    return
  fi
  echo "ok: ${1:-clean}"
}

configure "" ""
configure service_links_service \
  "replay_tool (replay_server/) links fixture_sender of another service's folder, actor/"
configure service_links_service_through_a_library \
  "sender_test (actor/) links fixture_replay_service of another service's folder, replay_server/"
configure bench_with_code "replay_bench (bench/) is not one *_main.cc"
configure production_links_bench "fixture_replay_service (replay_server/) links fixture_delay, a library of bench/"
configure forbidden_link "fixture_common must not link fixture_replay_storage"
configure include_unlinked \
  "actor/sender.cc (fixture_sender) includes replay_server/storage/storage.h of fixture_replay_storage"
((failures == 0)) || exit 1
echo "boundaries_test: every check holds"
