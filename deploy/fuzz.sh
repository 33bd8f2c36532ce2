#!/usr/bin/env bash
# Fuzzes every decoder of outside input (tests/fuzz) with libFuzzer: installs what is missing
# (deploy/setup.sh, which brings clang), builds the fuzz targets with clang, AddressSanitizer
# and UndefinedBehaviorSanitizer in build-fuzz/, then runs them (ctest label `fuzz`, as many
# at once as there are cores). By default each runs its fixed number of inputs from seed 1
# (about a minute each here): the same inputs on every machine, so CI's verdict depends on the
# code alone. FUZZ_SECONDS=N fuzzes each for N seconds from a random seed instead, to explore.
# A crash fails its test; its input is saved as build-fuzz/tests/fuzz/TARGET-crash-* (replay
# it: build-fuzz/tests/fuzz/TARGET_fuzzer FILE).
#
#   deploy/fuzz.sh                               # every target, the fixed runs (what CI runs)
#   FUZZ_SECONDS=600 deploy/fuzz.sh -R weights   # explore one target for 10 minutes
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
fuzz_dir=${FUZZ_BUILD_DIR:-$repo/build-fuzz}
seconds=${FUZZ_SECONDS:-0}
SKIP_BUILD=1 "$repo/deploy/setup.sh"

if [[ ! -f $fuzz_dir/build.ninja ]] ||
   ! grep -q "^HANABI_FUZZ_SECONDS:STRING=$seconds\$" "$fuzz_dir/CMakeCache.txt"; then
  echo "fuzz: configuring $fuzz_dir (clang, sanitizers)"
  cmake -S "$repo" -B "$fuzz_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DHANABI_FUZZ=ON \
    -DHANABI_FUZZ_SECONDS="$seconds" >/dev/null
fi
echo "fuzz: building the fuzz targets in $fuzz_dir"
cmake --build "$fuzz_dir" --target fuzzers --parallel "$(nproc)"
# The inputs earlier runs found: kept when exploring, dropped for the fixed runs.
((seconds > 0)) || rm -rf "$fuzz_dir/tests/fuzz/corpus"/*/*
cd "$fuzz_dir"
ctest --output-on-failure --parallel "$(nproc)" -L fuzz "$@"
