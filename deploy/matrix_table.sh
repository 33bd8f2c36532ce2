#!/usr/bin/env bash
# The matrix-game table: trains the two-step matrix game through the whole system (the real
# replay_server, learner and one actor on 127.0.0.1) once per seed for SAD and IQL, evaluates
# each final checkpoint greedily over 1,000 deals (build/learner/evaluate), and prints one row
# per seed and the mean of each method.
#
#   deploy/matrix_table.sh                      (20 seeds, SAD and IQL, 8,000 updates each)
#   deploy/matrix_table.sh --seeds 5 --methods sad --set actor.weights_poll_s=0.5
#   deploy/matrix_table.sh --min_sad_mean 9.9   (exit 1 when the SAD mean is lower: the slow test)
#
# Configs: deploy/configs/matrix_sad.textproto and matrix_iql.textproto (learner.seed and
# actor.seed are the seed; --set k=v,... overrides more fields of both). Builds first
# (deploy/setup.sh) unless SKIP_SETUP=1; KEEP_WORK=1 keeps the directory with every process's
# log (its path goes to stderr).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}
# shellcheck source=deploy/lib.sh
source "$repo/deploy/lib.sh"
usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }

for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

seeds=20
updates=8000
methods="sad iql"
min_sad_mean=
overrides=
while (($#)); do
  case $1 in
    --seeds) seeds=$2; shift 2 ;;
    --updates) updates=$2; shift 2 ;;
    --methods) methods=$2; shift 2 ;;
    --min_sad_mean) min_sad_mean=$2; shift 2 ;;
    --set) overrides=$2; shift 2 ;;
    *) echo "matrix_table.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ $seeds =~ ^[1-9][0-9]*$ ]] || { echo "matrix_table.sh: --seeds must be a positive number" >&2; exit 2; }
[[ $updates =~ ^[1-9][0-9]*$ ]] || { echo "matrix_table.sh: --updates must be a positive number" >&2; exit 2; }
for m in $methods; do
  [[ $m == sad || $m == iql ]] || { echo "matrix_table.sh: unknown method '$m' (sad, iql)" >&2; exit 2; }
done

[[ ${SKIP_SETUP:-0} == 1 ]] || "$repo/deploy/setup.sh" >/dev/null

work=$(mktemp -d)
pids=()
cleanup() {  # the newest first: the actor flushes its episodes while the replay server is up
  local i
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    kill -TERM "${pids[i]}" 2>/dev/null || true
    wait "${pids[i]}" 2>/dev/null || true
  done
  pids=()
}
trap 'cleanup; [[ -n ${KEEP_WORK:-} ]] && echo "work: $work" >&2 || rm -rf "$work"' EXIT
trap 'exit 130' INT TERM

# One seed of one method: prints the greedy mean score over 1,000 deals.
run_one() {  # method, seed
  local config=$repo/deploy/configs/matrix_$1.textproto dir=$work/$1-$2
  mkdir -p "$dir"
  local set="learner.seed=$2,actor.seed=$2,learner.max_updates=$updates,learner.eval_interval=0"
  [[ -z $overrides ]] || set="$set,$overrides"
  "$build_dir/replay_server/replay_server" --config "$config" --listen 127.0.0.1:0 \
    --port_file "$dir/replay.port" --set "$set" >"$dir/replay_server.log" 2>&1 &
  pids+=($!)
  local replay_port learner_port
  replay_port=$(wait_port "$dir/replay.port" "${pids[-1]}" "$dir") || return 1
  "$build_dir/learner/learner" --config "$config" --port_file "$dir/learner.port" \
    --set "$set,learner.listen_address=127.0.0.1:0,learner.http_address=,learner.replay_address=127.0.0.1:$replay_port,learner.checkpoint_dir=$dir/checkpoints" \
    >"$dir/learner.log" 2>&1 &
  local learner_pid=$!
  pids+=($learner_pid)
  learner_port=$(wait_port "$dir/learner.port" "$learner_pid" "$dir") || return 1
  "$build_dir/actor/actor" --learner "127.0.0.1:$learner_port" --replay "127.0.0.1:$replay_port" \
    --actor_id "matrix-$1-$2" >"$dir/actor.log" 2>&1 &
  pids+=($!)
  # The learner exits 0 after its updates, with a final checkpoint.
  wait "$learner_pid" || { echo "matrix_table.sh: the learner failed; see $dir/learner.log" >&2; return 1; }
  cleanup
  "$build_dir/learner/evaluate" --checkpoint "$dir/checkpoints" --games 1000 --seed 99 2>"$dir/evaluate.log" |
    sed -n 's/.*mean score \([0-9.]*\) .*/\1/p'
}

declare -A sums
printf '%-6s' seed
for m in $methods; do printf ' %8s' "${m^^}"; done
echo
for ((s = 1; s <= seeds; s++)); do
  printf '%-6d' "$s"
  for m in $methods; do
    score=$(run_one "$m" "$s")
    [[ -n $score ]] || { echo; echo "matrix_table.sh: no score for $m seed $s" >&2; exit 1; }
    printf ' %8.3f' "$score"
    sums[$m]=$(awk -v a="${sums[$m]:-0}" -v b="$score" 'BEGIN { print a + b }')
  done
  echo
done
printf '%-6s' mean
for m in $methods; do printf ' %8.3f' "$(awk -v a="${sums[$m]}" -v n="$seeds" 'BEGIN { print a / n }')"; done
echo
echo "(greedy score over 1,000 deals of each seed's final checkpoint, $updates updates; paper: SAD 9.97 +/- 0.02, IQL about 9.5, over 100 seeds)"
if [[ -n $min_sad_mean && " $methods " == *" sad "* ]]; then
  sad_mean=$(awk -v a="${sums[sad]}" -v n="$seeds" 'BEGIN { print a / n }')
  if awk -v m="$sad_mean" -v t="$min_sad_mean" 'BEGIN { exit !(m < t) }'; then
    echo "matrix_table.sh: SAD's mean $sad_mean is below $min_sad_mean" >&2
    exit 1
  fi
fi
