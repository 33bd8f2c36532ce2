#!/usr/bin/env bash
# The main job. Until the training services exist this builds everything (deploy/setup.sh),
# plays one sample Hanabi game with random legal moves, and runs the engine's benchmark.
#
#   deploy/local.sh [--players N] [--seed S]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}
"$repo/deploy/setup.sh"

"$build_dir/common/hanabi_sample_game" "$@"
echo
echo "== engine benchmark (steps/s, one thread) =="
"$build_dir/common/hanabi_benchmark" --benchmark_min_time=0.5
