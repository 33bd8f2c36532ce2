#!/usr/bin/env bash
# Runs the test suite: installs what is missing and builds first (deploy/setup.sh), then runs
# every test except those labelled `slow`.
#
#   deploy/test.sh            # unit and integration tests
#   deploy/test.sh --all      # also the slow ones
#   deploy/test.sh -L unit    # any other ctest arguments are passed on
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}
"$repo/deploy/setup.sh"

args=(-LE slow)
if [[ ${1:-} == --all ]]; then
  args=()
  shift
fi
cd "$build_dir"
ctest --output-on-failure --parallel "$(nproc)" "${args[@]}" "$@"
