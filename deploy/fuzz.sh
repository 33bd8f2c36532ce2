#!/usr/bin/env bash
# Fuzzes every decoder of outside input (tests/fuzz) with libFuzzer: installs what is missing
# (deploy/setup.sh, which brings clang), builds the fuzz targets with clang, AddressSanitizer
# and UndefinedBehaviorSanitizer in build-fuzz/, then runs each for FUZZ_SECONDS (ctest label
# `fuzz`, as many at once as there are cores). A crash fails its test; its input is saved as
# build-fuzz/tests/fuzz/TARGET-crash-* (replay it: build-fuzz/tests/fuzz/TARGET_fuzzer FILE).
#
#   deploy/fuzz.sh                          # every target, 60 s each (what CI runs)
#   FUZZ_SECONDS=600 deploy/fuzz.sh -R weights   # longer, one target (other ctest arguments pass on)
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
fuzz_dir=${FUZZ_BUILD_DIR:-$repo/build-fuzz}
seconds=${FUZZ_SECONDS:-60}
SKIP_BUILD=1 "$repo/deploy/setup.sh"

if [[ ! -f $fuzz_dir/build.ninja ]] ||
   ! grep -q "^HANABI_FUZZ_SECONDS:STRING=$seconds\$" "$fuzz_dir/CMakeCache.txt"; then
  echo "fuzz: configuring $fuzz_dir (clang, sanitizers, $seconds s per target)"
  cmake -S "$repo" -B "$fuzz_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DHANABI_FUZZ=ON \
    -DHANABI_FUZZ_SECONDS="$seconds" >/dev/null
fi
echo "fuzz: building the fuzz targets in $fuzz_dir"
cmake --build "$fuzz_dir" --target fuzzers --parallel "$(nproc)"
cd "$fuzz_dir"
ctest --output-on-failure --parallel "$(nproc)" -L fuzz "$@"
