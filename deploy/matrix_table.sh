#!/usr/bin/env bash
# The small games' tables, trained through the whole system (the real replay_server, learner
# and one actor on 127.0.0.1) once per seed and method; each final checkpoint is evaluated
# greedily over 1,000 games (build/learner/evaluate).
#
# --game matrix (the default): the SAD paper's two-step matrix game, SAD and IQL. One row per
# seed, then each method's mean.
#   deploy/matrix_table.sh                      (20 seeds, SAD and IQL, 8,000 updates each)
#   deploy/matrix_table.sh --seeds 5 --methods sad --set actor.weights_poll_s=0.5
#   deploy/matrix_table.sh --min_sad_mean 9.9   (exit 1 when the SAD mean is lower: the slow test)
#
# --game lever: the Other-Play paper's lever game, self-play (IQL) and Other-Play (IQL with
# game.shuffle_color), in the paper's payoffs (1.0, 0.9, 0). Per seed each method's self-play
# score, then each method's cross-play: the mean over every ordered pair of two different
# seeds' agents (evaluate --cross_play). Its last line is
#   lever: self-play X, cross-play Y, other-play self-play Z, other-play cross-play W
#   deploy/matrix_table.sh --game lever --seeds 10
#   deploy/matrix_table.sh --game lever --min_op_cross_play 0.85   (exit 1 when lower)
#
# Configs: deploy/configs/matrix_{sad,iql}.textproto and lever_iql{,_op}.textproto
# (learner.seed and actor.seed are the seed; --set k=v,... overrides more fields of each).
# Builds first (deploy/setup.sh) unless SKIP_SETUP=1; KEEP_WORK=1 keeps the directory with every
# process's log (its path goes to stderr).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}
# shellcheck source=deploy/lib.sh
source "$repo/deploy/lib.sh"
usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }

for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

game=matrix
seeds=20
updates=8000
methods=
min_sad_mean=
min_op_cross_play=
overrides=
while (($#)); do
  [[ $# -ge 2 ]] || { echo "matrix_table.sh: $1 needs a value (see --help)" >&2; exit 2; }
  case $1 in
    --game) game=$2; shift 2 ;;
    --seeds) seeds=$2; shift 2 ;;
    --updates) updates=$2; shift 2 ;;
    --methods) methods=$2; shift 2 ;;
    --min_sad_mean) min_sad_mean=$2; shift 2 ;;
    --min_op_cross_play) min_op_cross_play=$2; shift 2 ;;
    --set) overrides=$2; shift 2 ;;
    *) echo "matrix_table.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ $seeds =~ ^[1-9][0-9]*$ ]] || { echo "matrix_table.sh: --seeds must be a positive number" >&2; exit 2; }
[[ $updates =~ ^[1-9][0-9]*$ ]] || { echo "matrix_table.sh: --updates must be a positive number" >&2; exit 2; }
case $game in
  matrix)
    methods=${methods:-sad iql}
    for m in $methods; do
      [[ $m == sad || $m == iql ]] || { echo "matrix_table.sh: unknown method '$m' (sad, iql)" >&2; exit 2; }
    done
    [[ -z $min_op_cross_play ]] || { echo "matrix_table.sh: --min_op_cross_play is for --game lever" >&2; exit 2; } ;;
  lever)
    [[ -z $methods ]] || { echo "matrix_table.sh: --methods is for --game matrix (the lever table has both of its)" >&2; exit 2; }
    [[ -z $min_sad_mean ]] || { echo "matrix_table.sh: --min_sad_mean is for --game matrix" >&2; exit 2; }
    ((seeds >= 2)) || { echo "matrix_table.sh: --game lever needs --seeds 2 or more (cross-play pairs seeds)" >&2; exit 2; }
    methods="iql iql_op" ;;
  *) echo "matrix_table.sh: unknown game '$game' (matrix, lever)" >&2; exit 2 ;;
esac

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

# One seed of one method: prints the greedy mean score over 1,000 deals; its checkpoints stay in
# $work/METHOD-SEED/checkpoints.
run_one() {  # method, seed
  local config=$repo/deploy/configs/${game}_$1.textproto dir=$work/$1-$2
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
    --actor_id "$game-$1-$2" >"$dir/actor.log" 2>&1 &
  pids+=($!)
  # The learner exits 0 after its updates, with a final checkpoint.
  wait "$learner_pid" || { echo "matrix_table.sh: the learner failed; see $dir/learner.log" >&2; return 1; }
  cleanup
  "$build_dir/learner/evaluate" --checkpoint "$dir/checkpoints" --games 1000 --seed 99 2>"$dir/evaluate.log" |
    sed -n 's/.*mean score \([0-9.]*\) .*/\1/p'
}

declare -A sums
# The lever game's scores are in tenths of the paper's payoffs (common/hanabi/lever_game.h).
scale=1
[[ $game == lever ]] && scale=10
printf '%-6s' seed
for m in $methods; do
  label=${m^^}
  [[ $m == iql_op ]] && label=IQL+OP
  printf ' %8s' "$label"
done
echo
for ((s = 1; s <= seeds; s++)); do
  printf '%-6d' "$s"
  for m in $methods; do
    score=$(run_one "$m" "$s")
    [[ -n $score ]] || { echo; echo "matrix_table.sh: no score for $m seed $s" >&2; exit 1; }
    score=$(awk -v a="$score" -v k="$scale" 'BEGIN { print a / k }')
    printf ' %8.3f' "$score"
    sums[$m]=$(awk -v a="${sums[$m]:-0}" -v b="$score" 'BEGIN { print a + b }')
  done
  echo
done
printf '%-6s' mean
for m in $methods; do printf ' %8.3f' "$(awk -v a="${sums[$m]}" -v n="$seeds" 'BEGIN { print a / n }')"; done
echo
if [[ $game == matrix ]]; then
  echo "(greedy score over 1,000 deals of each seed's final checkpoint, $updates updates; paper: SAD 9.97 +/- 0.02, IQL about 9.5, over 100 seeds)"
  if [[ -n $min_sad_mean && " $methods " == *" sad "* ]]; then
    sad_mean=$(awk -v a="${sums[sad]}" -v n="$seeds" 'BEGIN { print a / n }')
    if awk -v m="$sad_mean" -v t="$min_sad_mean" 'BEGIN { exit !(m < t) }'; then
      echo "matrix_table.sh: SAD's mean $sad_mean is below $min_sad_mean" >&2
      exit 1
    fi
  fi
  exit 0
fi

# Cross-play: every ordered pair of two seeds' agents of a method, 1,000 games each; prints the
# mean of the off-diagonal cells in the paper's payoffs.
cross_play() {  # method
  local list="" s json=$work/cross_play_$1.json
  for ((s = 1; s <= seeds; s++)); do list+="${list:+,}$work/$1-$s/checkpoints"; done
  "$build_dir/learner/evaluate" --cross_play "$list" --games 1000 --seed 99 \
    --cross_play_json "$json" >"$work/cross_play_$1.txt" 2>"$work/cross_play_$1.log" ||
    { echo "matrix_table.sh: cross-play of $1 failed; see $work/cross_play_$1.log" >&2; return 1; }
  # "mean": [[a, b, ...], [...], ...]: row i, column j.
  sed 's/.*"mean": \[\[\(.*\)\]\], "sem".*/\1/' "$json" | sed 's/\], \[/\n/g' |
    awk -F', ' -v k="$scale" '{ for (j = 1; j <= NF; ++j) if (j != NR) { sum += $j; n++ } }
      END { printf "%.3f", sum / n / k }'
}
sp=$(awk -v a="${sums[iql]}" -v n="$seeds" 'BEGIN { printf "%.3f", a / n }')
op=$(awk -v a="${sums[iql_op]}" -v n="$seeds" 'BEGIN { printf "%.3f", a / n }')
sp_xp=$(cross_play iql)
op_xp=$(cross_play iql_op)
echo "(self-play: greedy score over 1,000 games of each seed's final checkpoint, $updates updates; cross-play: the mean over the $((seeds * (seeds - 1))) ordered pairs of different seeds' agents, 1,000 games each; the Other-Play paper: cross-play about 0.1 without Other-Play, 0.9 with)"
echo "lever: self-play $sp, cross-play $sp_xp, other-play self-play $op, other-play cross-play $op_xp"
if [[ -n $min_op_cross_play ]] && awk -v m="$op_xp" -v t="$min_op_cross_play" 'BEGIN { exit !(m < t) }'; then
  echo "matrix_table.sh: Other-Play's cross-play $op_xp is below $min_op_cross_play" >&2
  exit 1
fi
