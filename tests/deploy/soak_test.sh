#!/usr/bin/env bash
# The soak (label slow): deploy/local.sh with 8 actor processes on deploy/configs/sad_2p_cpu
# (Hanabi-Full, the 128-unit network, the replay's rate limiter at one sample per insert) for
# 10 minutes of training. Checks:
#   - every process's resident memory levels off: over the second half of the soak it grows by
#     at most 15% + 32 MB of what it held at half time (a leak at a steady rate grows as much in
#     each half and fails). Growth that levels off is expected: episodes get longer as the
#     agents learn, so the replay's bytes and the learner's batches grow. The figures at the
#     start (the replay just full), half time and the end are printed;
#   - no line at level error or critical in any log;
#   - no episode rejected by the replay server;
#   - the learner's rate does not decay: updates/s over the last third of the run at least 0.7
#     times that over the first third.
# Last it prints one JSON line of figures: memory, the learner's rate, the replay's insert rate,
# the share of time the actors' inserts waited on the rate limiter (how far the learner keeps
# up with the actors), and what the replay's episodes take by its own count (to set against
# its resident memory).
#
#   tests/deploy/soak_test.sh REPO BUILD_DIR [--actors N] [--minutes M]
set -euo pipefail
repo=${1:?usage: soak_test.sh REPO BUILD_DIR [--actors N] [--minutes M]}
build_dir=${2:?usage: soak_test.sh REPO BUILD_DIR [--actors N] [--minutes M]}
shift 2
actors=8 minutes=10
while (($#)); do
  case $1 in
    --actors) actors=$2; shift 2 ;;
    --minutes) minutes=$2; shift 2 ;;
    *) echo "soak_test: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
command -v jq >/dev/null || { echo "FAIL: no jq (deploy/setup.sh installs it)" >&2; exit 1; }
# shellcheck source=tests/deploy/local_run.sh
source "$(dirname "${BASH_SOURCE[0]}")/local_run.sh"
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"

config=$repo/deploy/configs/sad_2p_cpu.textproto
capacity=4096
# Evaluation off: its games would make the learner's rate jump.
SKIP_SETUP=1 BUILD_DIR=$build_dir "$repo/deploy/local.sh" --config "$config" --run_dir "$run" \
  --actors "$actors" --set "learner.eval_interval=0,learner.log_interval_s=10" \
  >"$tmp/local.out" 2>&1 &
local_pid=$!

field() { jq -r ".$1 // 0" <<<"$2"; }
# name pid per line, for every service process.
processes() {
  local p
  p=$(pgrep -f -- "replay_server --config .*--port_file $run/replay.port" | head -1) && echo "replay $p"
  p=$(pgrep -f -- "learner --config .*--port_file $run/learner.port" | head -1) && echo "learner $p"
  local i=0
  for p in $(pgrep -f -- "actor/actor --learner 127.0.0.1:$(cat "$run/learner.port" 2>/dev/null) "); do
    echo "actor-$i $p"; i=$((i + 1))
  done
}
# name rss_mb per line.
rss() {
  while read -r name p; do
    echo "$name $(( $(ps -o rss= -p "$p" 2>/dev/null || echo 0) / 1024 ))"
  done < <(processes)
}

# Training starts, and the replay fills (the status in $s).
filled_and_training() {
  kill -0 "$local_pid" 2>/dev/null || fail "local.sh exited"
  s=$(learner_status)
  [[ -n $s ]] && (( $(field replay_size "$s") >= capacity )) && (( $(field updates "$s") > 0 ))
}
poll_until 600 0.5 filled_and_training || true  # the replay's size is checked below
(( $(field replay_size "$s") >= capacity )) || fail "the replay did not fill within 10 minutes"
rss >"$tmp/rss_start"
# What the replay's episodes take, from its latest stats line ("held X MB").
held_mb() {
  (grep -h "replay: size" "$run/logs/replay_server.log" || true) | tail -1 |
    sed -n 's/.* held \([0-9.]*\) MB.*/\1/p'
}
held_start=$(held_mb)
((  $(wc -l <"$tmp/rss_start") == actors + 2 )) || fail "not every process is running: $(cat "$tmp/rss_start")"
echo "soak_test: the replay is full; measuring for $minutes minutes with $actors actors"

# Samples of (seconds, updates, insert wait seconds) every 10 s.
start_s=$(date +%s)
: >"$tmp/samples"
while (( $(date +%s) - start_s < minutes * 60 )); do
  [[ -f $tmp/rss_mid ]] || (( $(date +%s) - start_s < minutes * 30 )) || rss >"$tmp/rss_mid"
  kill -0 "$local_pid" 2>/dev/null || fail "local.sh exited during the soak"
  s=$(learner_status)
  echo "$(( $(date +%s) - start_s )) $(field updates "$s") $(field replay_insert_wait_s "$s") $(field replay_insert_rate "$s")" >>"$tmp/samples"
  sleep 10
done
rss >"$tmp/rss_end"
held_end=$(held_mb)
grep -q "restarting" "$tmp/local.out" && fail "a service died during the soak: $(grep restarting "$tmp/local.out")"

# The figures, then the checks.
summary=$(awk -v actors="$actors" '
  { t[NR] = $1; u[NR] = $2; w[NR] = $3; r[NR] = $4; n = NR }
  END {
    third = int(n / 3)
    first = (u[third + 1] - u[1]) / (t[third + 1] - t[1])
    last = (u[n] - u[n - third]) / (t[n] - t[n - third])
    rate = 0; for (i = 1; i <= n; i++) rate += r[i]; rate /= n
    wait = (w[n] - w[1]) / ((t[n] - t[1]) * actors)
    printf "%.3f %.3f %.1f %.3f", first, last, rate, wait
  }' "$tmp/samples")
read -r first last insert_rate wait_share <<<"$summary"
join <(sort "$tmp/rss_start") <(sort "$tmp/rss_mid") | join - <(sort "$tmp/rss_end") >"$tmp/rss"
memory=$(awk '{printf "%s\"%s\": [%d, %d, %d]", (NR > 1 ? ", " : ""), $1, $2, $3, $4}' "$tmp/rss")
echo "{\"actors\": $actors, \"minutes\": $minutes, \"rss_mb_start_mid_end\": {$memory}," \
  "\"updates_per_s_first_last_third\": [$first, $last], \"replay_insert_rate\": $insert_rate," \
  "\"insert_wait_share\": $wait_share, \"replay_held_mb_start_end\": [${held_start:-null}, ${held_end:-null}]}"

while read -r name start mid end; do
  (( end <= mid * 115 / 100 + 32 )) ||
    fail "$name did not level off: $start MB at the start, $mid MB at half time, $end MB at the end"
done <"$tmp/rss"
if grep -n "\[error\]\|\[critical\]" "$run"/logs/*.log >"$tmp/errors"; then
  head -5 "$tmp/errors" >&2
  fail "$(wc -l <"$tmp/errors") error lines in the logs"
fi
rejected=$(grep -h "replay: size" "$run/logs/replay_server.log" | tail -1 | sed -n 's/.*rejected \[\([^]]*\)\].*/\1/p')
[[ -z $rejected ]] || fail "the replay rejected episodes: $rejected"
awk -v f="$first" -v l="$last" 'BEGIN { exit !(l >= 0.7 * f) }' ||
  fail "the learner slowed from $first to $last updates/s"
echo "soak_test: passed"
