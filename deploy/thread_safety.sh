#!/usr/bin/env bash
# Checks the code's thread-safety annotations (ABSL_GUARDED_BY, ABSL_EXCLUSIVE_LOCKS_REQUIRED,
# ...) with clang's -Wthread-safety, as errors. GCC, which builds the project, ignores them.
# It is a syntax-only pass: every project source of the ordinary build (compile_commands.json
# of build/, generated protobuf code left out) is parsed once by clang++ with the flags it was
# built with; nothing is compiled. Installs and builds what is missing first (deploy/setup.sh;
# the build makes the generated headers the sources include).
#
#   deploy/thread_safety.sh            # every source, as many at once as there are cores
#   deploy/thread_safety.sh actor/     # only the sources whose path contains actor/
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}
filter=${1:-}
"$repo/deploy/setup.sh" >/dev/null
db=$build_dir/compile_commands.json
[[ -f $db ]] || { echo "thread_safety: no $db (configure with CMAKE_EXPORT_COMPILE_COMMANDS)" >&2; exit 1; }
command -v clang++ >/dev/null || { echo "thread_safety: no clang++ (deploy/setup.sh installs clang)" >&2; exit 1; }

# One line per source: its directory, a tab, its command with the compiler, the output and the
# dependency-file flags taken off.
jobs=$(mktemp)
trap 'rm -f "$jobs"' EXIT
jq -r --arg repo "$repo/" --arg build "$build_dir/" --arg filter "$filter" '
  .[] | select((.file | startswith($repo)) and (.file | startswith($build) | not)
               and (.file | contains($filter)))
      | "\(.directory)\t\(.command)"' "$db" |
  sed -E 's/\t[^ ]*(ccache )?[^ ]*[gc]\+\+ /\t/; s/ -o [^ ]+//; s/ -MD//; s/ -M[TF] [^ ]+//g; s/ -c / /' \
  >"$jobs"
count=$(wc -l <"$jobs")
((count > 0)) || { echo "thread_safety: no sources match '$filter'" >&2; exit 1; }
echo "thread_safety: clang -Wthread-safety over $count sources"
# shellcheck disable=SC2016  # expanded by the inner bash
xargs -d '\n' -P "$(nproc)" -I{} bash -c '
  IFS=$'"'"'\t'"'"' read -r dir flags <<<"$1"
  cd "$dir"
  # eval: the flags are shell words as CMake quoted them (-DDIR=\"...\").
  eval "clang++ $flags" -fsyntax-only -Wno-everything -Wthread-safety -Werror=thread-safety ||
    { echo "thread_safety: FAILED: ${flags##* }" >&2; exit 1; }
' _ {} <"$jobs" || { echo "thread_safety: FAILED (the errors are above)" >&2; exit 1; }
echo "thread_safety: no thread-safety warning in $count sources"
