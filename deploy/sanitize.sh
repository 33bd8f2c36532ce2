#!/usr/bin/env bash
# Runs the unit tests labelled `sanitize` (the engine's and the replay server's) built with
# AddressSanitizer and UndefinedBehaviorSanitizer (GCC, build-sanitize/): any memory error,
# leak or undefined behaviour fails its test, with the report in the test's output. Installs
# what is missing first (deploy/setup.sh). Extra arguments go to ctest.
#
#   deploy/sanitize.sh                  # what CI runs
#   deploy/sanitize.sh -R replay        # only the replay server's
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${SANITIZE_BUILD_DIR:-$repo/build-sanitize}
SKIP_BUILD=1 "$repo/deploy/setup.sh"

# Configured every time (quick once done), so that the list of tests below is current.
echo "sanitize: configuring $build_dir (AddressSanitizer, UndefinedBehaviorSanitizer)"
cmake -S "$repo" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DHANABI_SANITIZE=ON >/dev/null
# Each test is built by the target of its name.
mapfile -t tests < <(cd "$build_dir" && ctest -N -L sanitize | sed -n 's/^ *Test *#[0-9]*: //p')
((${#tests[@]} > 0)) || { echo "sanitize: no test labelled sanitize" >&2; exit 1; }
echo "sanitize: building ${tests[*]} in $build_dir"
cmake --build "$build_dir" --target "${tests[@]}" --parallel "$(nproc)"
cd "$build_dir"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
ctest --output-on-failure --parallel "$(nproc)" -L sanitize "$@"
