#!/usr/bin/env bash
# The chaos test (label slow): the default deploy/local.sh run (the CPU profile) with two actor
# processes, and every 2-4 minutes one fault at random from:
#   kill9       SIGKILL of any service (the replay server, the learner, an actor)
#   sigstop     SIGSTOP of any service for 60 s, then SIGCONT
#   disk_full   the replay's store or the learner's checkpoint directory full for 60 s (each on
#               a tmpfs of its own, filled by one file: needs root and mount; else not drawn)
#   poison      two episodes no policy plays, sent as any actor-token holder could: a finite
#               reward of 1e30 and an initial priority of 1e300 (both must be refused)
#   http_crowd  16 slow-header clients and 1,000 idle connections on the learner's HTTP port
#               for 60 s (its /status asked every 5 s meanwhile, each within 2 s)
#   idle_streams 256 idle insert streams for 60 s
#   partition   the links to one service (the replay's port or the learner's) cut for 60 s by
#               dropping their packets (nft on the loopback: needs root and nftables; else not
#               drawn)
# Before it, unless --baseline_score S or --no_baseline, a fault-free run of the same length on
# the same machine. At the end it stops the run (SIGTERM: final checkpoints), audits the replay
# against every episode the actors saw acknowledged, evaluates the final checkpoint greedily,
# and prints one JSON object: the faults by kind, restarts per service, acknowledged episodes
# and how many the replay holds or evicted by policy (by digest), the longest gap in training,
# non-finite weights seen, processes stuck, and the score beside the fault-free run's. It fails
# unless: at least one fault per 4 minutes, nothing acknowledged lost, no non-finite weights,
# no process stuck, and the score at least 80% of the fault-free run's.
#
#   tests/deploy/chaos_test.sh [--minutes M] [--seed N] [--baseline_score S | --no_baseline]
#                              [--games G] [--kinds K,...] [REPO [BUILD_DIR]]
#
#   --minutes M          length of each run (default 30)
#   --seed N             the faults' draw (default: from the clock; printed)
#   --baseline_score S   the fault-free run's score, from an earlier run on this machine
#   --no_baseline        no fault-free run and no score check
#   --games G            greedy games of the final evaluation (default 1000)
#   --kinds K,...        draw only these fault kinds (default: every one this machine can
#                        inject), to look at one closely
set -eEuo pipefail
minutes=30
seed=$(( $(date +%s%N) % 1000000 ))
baseline_score=
run_baseline=1
games=1000
only_kinds=
args=()
while (($#)); do
  case $1 in
    --minutes) minutes=$2; shift 2 ;;
    --seed) seed=$2; shift 2 ;;
    --baseline_score) baseline_score=$2; run_baseline=0; shift 2 ;;
    --no_baseline) run_baseline=0; shift ;;
    --games) games=$2; shift 2 ;;
    --kinds) only_kinds=$2; shift 2 ;;
    -h|--help) sed -n '2,/^set -euo/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}" | sed '$d'; exit 0 ;;
    -*) echo "chaos_test: unknown option $1 (see --help)" >&2; exit 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
[[ $minutes =~ ^[1-9][0-9]*$ ]] || { echo "chaos_test: --minutes must be a positive number" >&2; exit 2; }
repo=${args[0]:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
build_dir=${args[1]:-$repo/build}
command -v jq >/dev/null || { echo "FAIL: no jq (deploy/setup.sh installs it)" >&2; exit 1; }
chaos_client=$build_dir/tests/chaos_client
[[ -x $chaos_client ]] || { echo "FAIL: no $chaos_client (build the tests first)" >&2; exit 1; }
# shellcheck source=tests/deploy/local_run.sh
source "$(dirname "${BASH_SOURCE[0]}")/local_run.sh"
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"
RANDOM=$seed
echo "chaos_test: seed $seed, $minutes minutes a run"

config=$repo/deploy/configs/sad_2p_cpu.textproto
mounts=()
nft_table=chaos_test_$$
stopped_pid=
crowd_pid=
fill_file=
undo_faults() {
  [[ -n $stopped_pid ]] && kill -CONT "$stopped_pid" 2>/dev/null || true
  [[ -n $crowd_pid ]] && kill "$crowd_pid" 2>/dev/null || true
  [[ -n $fill_file ]] && rm -f "$fill_file" || true
  nft delete table inet "$nft_table" 2>/dev/null || true
  stopped_pid= crowd_pid= fill_file=
}
chaos_cleanup() {
  undo_faults
  if [[ -n $local_pid ]] && kill -0 "$local_pid" 2>/dev/null; then
    kill -TERM "$local_pid" 2>/dev/null || true
    wait "$local_pid" 2>/dev/null || true
  fi
  local m
  for m in "${mounts[@]}"; do umount "$m" 2>/dev/null || true; done
  cleanup
}
trap chaos_cleanup EXIT
trap 'echo "chaos_test: stopped: \"$BASH_COMMAND\" failed (line $LINENO)" >&2' ERR

# Which fault kinds this machine can inject.
can_mount=0
if [[ $(id -u) == 0 ]] && mkdir -p "$tmp/probe" && mount -t tmpfs -o size=1m tmpfs "$tmp/probe" 2>/dev/null; then
  umount "$tmp/probe"
  can_mount=1
fi
can_partition=0
if [[ $(id -u) == 0 ]] && command -v nft >/dev/null && nft add table inet "$nft_table" 2>/dev/null; then
  nft delete table inet "$nft_table"
  can_partition=1
fi
kinds=(kill9 sigstop poison http_crowd idle_streams)
((can_mount)) && kinds+=(disk_full)
((can_partition)) && kinds+=(partition)
if [[ -n $only_kinds ]]; then
  wanted=()
  for k in ${only_kinds//,/ }; do
    [[ " ${kinds[*]} " == *" $k "* ]] || { echo "chaos_test: fault kind '$k' is unknown or cannot be injected here (${kinds[*]})" >&2; exit 2; }
    wanted+=("$k")
  done
  kinds=("${wanted[@]}")
fi
echo "chaos_test: fault kinds: ${kinds[*]}"

# The pid of service $1 of the run in directory $2 (an actor: any of them, at random).
pid_of() {
  local pids
  case $1 in
    replay) pids=$(pgrep -f -- "replay_server --config .*--port_file $2/replay.port" || true) ;;
    learner) pids=$(pgrep -f -- "learner --config .*--port_file $2/learner.port" || true) ;;
    actor) pids=$(pgrep -f -- "actor/actor --learner 127.0.0.1:$(cat "$2/learner.port" 2>/dev/null) " || true) ;;
  esac
  [[ -n $pids ]] || return 1
  mapfile -t pids <<<"$pids"
  echo "${pids[RANDOM % ${#pids[@]}]}"
}
service_names=(replay learner actor)
exited() { ! kill -0 "$1" 2>/dev/null; }

# fill DIR: takes every free byte of DIR's file system.
fill() {
  local free
  free=$(df -B1 --output=avail "$1" | tail -1)
  fill_file=$1/.chaos_fill
  fallocate -l "$((free > 4096 ? free - 4096 : 1))" "$fill_file" 2>/dev/null ||
    dd if=/dev/zero of="$fill_file" bs=1M 2>/dev/null || true
}

# The learner's /status JSON within 5 s (a stopped or crowded learner must not hang the test:
# local_run.sh's http_get has no deadline), or nothing.
status_json() {
  local port
  port=$(cat "$run/http.port" 2>/dev/null) || return 0
  timeout 5 bash -c 'exec 3<>"/dev/tcp/127.0.0.1/$1" && printf "GET /status HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n" >&3 && cat <&3' \
    _ "$port" 2>/dev/null | sed '1,/^\r$/d' || true
}
status_updates() { status_json | jq -r '.updates // empty' 2>/dev/null || true; }

# watch SECONDS: waits, recording the training progress every 5 s (and, during an HTTP crowd,
# whether /status answers within 2 s). Progress is a changed update count (a learner resumed
# from its checkpoint counts from there again).
last_progress=$(date +%s) last_updates=0 longest_gap=0 status_asks=0 status_slow=0
watch() {
  local until=$(( $(date +%s) + $1 )) n now t0 ok
  while (( $(date +%s) < until )); do
    t0=$(date +%s%N)
    n=$(status_updates)
    now=$(date +%s)
    if [[ -n $crowd_pid ]]; then
      status_asks=$((status_asks + 1))
      (( ($(date +%s%N) - t0) / 1000000 < 2000 )) && [[ -n $n ]] || status_slow=$((status_slow + 1))
    fi
    if [[ -n $n && $n != "$last_updates" ]]; then
      last_updates=$n
      last_progress=$now
    fi
    (( now - last_progress > longest_gap )) && longest_gap=$(( now - last_progress ))
    sleep 5
  done
}

declare -A faults=()
# inject: one fault at random, held for its 60 s.
inject() {
  local kind=${kinds[RANDOM % ${#kinds[@]}]} target pid result=
  case $kind in
    kill9|sigstop)
      target=${service_names[RANDOM % 3]}
      pid=$(pid_of "$target" "$run") || { echo "chaos_test: no $target to $kind"; return; }
      if [[ $kind == kill9 ]]; then
        kill -KILL "$pid"
        watch 60
      else
        kill -STOP "$pid"; stopped_pid=$pid
        watch 60
        kill -CONT "$pid" 2>/dev/null || true; stopped_pid=
      fi ;;
    disk_full)
      if ((RANDOM % 2)); then target=replay; fill "$run/store"; else target=learner; fill "$run/checkpoints"; fi
      watch 60
      rm -f "$fill_file"; fill_file= ;;
    poison)
      target=replay
      result=$("$chaos_client" --poison --replay "127.0.0.1:$(cat "$run/replay.port")" \
               --config "$config" 2>&1 | tail -1 || true)
      # Stored is the failure; no answer (the replay restarting after an earlier fault) is not.
      jq -e '.stored > 0' <<<"$result" >/dev/null 2>&1 && poison_stored=1
      watch 60 ;;
    http_crowd)
      target=learner
      "$chaos_client" --http_crowd "$(cat "$run/http.port")" --slow 16 --idle 1000 --seconds 60 \
        >"$tmp/crowd.out" 2>&1 &
      crowd_pid=$!
      watch 60
      wait "$crowd_pid" 2>/dev/null || true; crowd_pid=
      result=$(tail -1 "$tmp/crowd.out") ;;
    idle_streams)
      target=replay
      "$chaos_client" --idle_streams 256 --replay "127.0.0.1:$(cat "$run/replay.port")" \
        --seconds 60 >"$tmp/streams.out" 2>&1 &
      watch 60
      wait $! 2>/dev/null || true
      result=$(tail -1 "$tmp/streams.out") ;;
    partition)
      if ((RANDOM % 2)); then target=replay; port=$(cat "$run/replay.port"); else target=learner; port=$(cat "$run/learner.port"); fi
      nft add table inet "$nft_table"
      nft add chain inet "$nft_table" input '{ type filter hook input priority 0; }'
      nft add rule inet "$nft_table" input iifname lo tcp dport "$port" drop
      nft add rule inet "$nft_table" input iifname lo tcp sport "$port" drop
      watch 60
      nft delete table inet "$nft_table" ;;
  esac
  faults[$kind]=$(( ${faults[$kind]:-0} + 1 ))
  echo "chaos_test: $(date '+%T') $kind $target${result:+ $result} (updates $last_updates)"
}

poison_stored=0
# run_phase NAME FAULTS: a local.sh run of $minutes minutes in $tmp/NAME (faults: 1 or 0);
# leaves its figures in $tmp/NAME.json.
run_phase() {
  local name=$1 with_faults=$2
  run=$tmp/$name
  mkdir -p "$run/store" "$run/checkpoints" "$run/logs"
  if ((can_mount)); then
    mount -t tmpfs -o size=6g tmpfs "$run/store" && mounts+=("$run/store")
    mount -t tmpfs -o size=2g tmpfs "$run/checkpoints" && mounts+=("$run/checkpoints")
  fi
  local set="replay.checkpoint_path=$run/store/replay.ckpt,actor.acknowledged_log=$run/acknowledged.log"
  SKIP_SETUP=1 BUILD_DIR=$build_dir "$repo/deploy/local.sh" --config "$config" --run_dir "$run" \
    --actors 2 --set "$set" >"$tmp/$name.local.out" 2>&1 &
  local_pid=$!
  faults=() last_updates=0 longest_gap=0 status_asks=0 status_slow=0
  poll_until 300 1 test -s "$run/http.port" || fail "$name: the run did not start"
  local start end next
  start=$(date +%s)
  end=$(( start + minutes * 60 ))
  last_progress=$start
  next=$(( start + 120 + RANDOM % 121 ))
  while (( $(date +%s) < end )); do
    kill -0 "$local_pid" 2>/dev/null || fail "$name: local.sh ended during the run"
    if ((with_faults)) && (( $(date +%s) >= next && $(date +%s) + 60 < end )); then
      inject
      next=$(( $(date +%s) + 60 + RANDOM % 121 ))  # the next within 2-4 minutes of this one
    else
      watch 5
    fi
  done
  # Nothing stuck: every service running and answering, training going on in the last minute.
  local stuck=0 before
  before=$last_updates
  watch 60
  [[ $last_updates != "$before" ]] || { echo "chaos_test: training made no progress in the last minute"; stuck=$((stuck + 1)); }
  for s in replay learner; do pid_of "$s" "$run" >/dev/null || { echo "chaos_test: no $s process"; stuck=$((stuck + 1)); }; done
  (( $(pgrep -fc -- "actor/actor --learner 127.0.0.1:$(cat "$run/learner.port") ") == 2 )) ||
    { echo "chaos_test: not 2 actor processes"; stuck=$((stuck + 1)); }
  "$build_dir/common/rpc/health_probe" --address "127.0.0.1:$(cat "$run/replay.port")" >/dev/null 2>&1 ||
    { echo "chaos_test: the replay server's health check fails"; stuck=$((stuck + 1)); }
  local skipped
  skipped=$(status_json | jq -r '.skipped_nonfinite_steps // 0' 2>/dev/null || echo 0)
  # Stop: final checkpoints, within 3 minutes.
  kill -TERM "$local_pid"
  poll_until 180 1 exited "$local_pid" || { echo "chaos_test: local.sh did not stop within 3 minutes"; stuck=$((stuck + 1)); }
  wait "$local_pid" 2>/dev/null || true
  local_pid=
  # Restarts per service, as local.sh logged them.
  local restarts
  restarts=$( (grep -o 'local.sh: [a-z0-9-]* exited with code [0-9]*; restarting' "$tmp/$name.local.out" || true) |
             awk '{sub(/-[0-9]+$/, "", $2); n[$2]++} END {printf "{"; s=""; for (k in n) {printf "%s\"%s\": %d", s, k, n[k]; s=", "} printf "}"}')
  # The audit: every acknowledged episode held with its content, or evicted by the replay's
  # policy. Eviction is FIFO by key, and an actor's acknowledgements arrive in key order (one
  # stream at a time, answered in order; a resend on a new stream gets newer keys), which is
  # the order of its lines in the log: so of each (actor, incarnation) the held episodes must
  # be the last ones it logged, and one missing after the first one held is lost.
  sort -u "$run/acknowledged.log" >"$tmp/$name.acknowledged"
  "$build_dir/replay_server/replay_server" --config "$config" --list_episodes \
    --set "replay.checkpoint_path=$run/store/replay.ckpt" >"$tmp/$name.held" 2>"$tmp/$name.list.err" ||
    { cat "$tmp/$name.list.err" >&2; fail "$name: replay_server --list_episodes failed"; }
  awk '{print $2, $3, $4, $6}' "$tmp/$name.held" | sort -u >"$tmp/$name.held_ids"
  comm -23 "$tmp/$name.acknowledged" "$tmp/$name.held_ids" >"$tmp/$name.missing"
  local lost
  lost=$(awk 'NR == FNR {held[$0] = 1; next}
              !seen[$0]++ {
                k = $1 " " $2; i = ++count[k]
                if ($0 in held) { if (!(k in first)) first[k] = i }
                else missing[k SUBSEP i] = 1
              }
              END {
                for (m in missing) { split(m, p, SUBSEP); if ((p[1] in first) && p[2] > first[p[1]]) n++ }
                print n + 0
              }' "$tmp/$name.held_ids" "$run/acknowledged.log")
  local acknowledged held missing nonfinite
  acknowledged=$(wc -l <"$tmp/$name.acknowledged")
  held=$(wc -l <"$tmp/$name.held")
  missing=$(wc -l <"$tmp/$name.missing")
  nonfinite=$(cat "$run"/logs/*.log | grep -c "not finite" || true)
  "$build_dir/learner/evaluate" --checkpoint "$run/checkpoints" --games "$games" --parallel 8 \
    >"$tmp/$name.evaluate" 2>&1 || { tail "$tmp/$name.evaluate" >&2; fail "$name: evaluate failed"; }
  local score
  score=$(grep -o 'mean score [0-9.]*' "$tmp/$name.evaluate" | awk '{print $3}')
  local kinds_json="{}"
  for k in "${!faults[@]}"; do kinds_json=$(jq -c --arg k "$k" --argjson n "${faults[$k]}" '. + {($k): $n}' <<<"$kinds_json"); done
  jq -n --argjson faults "$kinds_json" --argjson restarts "$restarts" \
    --argjson acknowledged "$acknowledged" --argjson held "$held" \
    --argjson evicted "$((missing - lost))" --argjson lost "$lost" \
    --argjson gap "$longest_gap" --argjson skipped "${skipped:-0}" --argjson nonfinite "$nonfinite" \
    --argjson stuck "$stuck" --argjson score "${score:-0}" --argjson poison_stored "$poison_stored" \
    --argjson asks "$status_asks" --argjson slow "$status_slow" --argjson updates "$last_updates" \
    '{faults: $faults, faults_total: ($faults | add // 0), restarts: $restarts,
      acknowledged_episodes: $acknowledged, held: $held, evicted_by_policy: $evicted,
      lost: $lost, longest_training_gap_s: $gap, updates: $updates,
      skipped_nonfinite_steps: $skipped, nonfinite_weights_seen: $nonfinite,
      poison_stored: $poison_stored, status_during_http_crowd: {asked: $asks, unanswered_in_2s: $slow},
      processes_stuck: $stuck, greedy_score: $score}' >"$tmp/$name.json"
  for m in "${mounts[@]}"; do umount "$m" 2>/dev/null || true; done
  mounts=()
}

if ((run_baseline)); then
  echo "chaos_test: the fault-free run ($minutes minutes)"
  run_phase baseline 0
  baseline_score=$(jq -r .greedy_score "$tmp/baseline.json")
  echo "chaos_test: fault-free: $(jq -c . "$tmp/baseline.json")"
fi
echo "chaos_test: the run with faults ($minutes minutes)"
run_phase chaos 1
result=$(jq --argjson minutes "$minutes" --argjson seed "$seed" --arg kinds "${kinds[*]}" \
  --argjson baseline "${baseline_score:-null}" \
  '. + {minutes: $minutes, seed: $seed, fault_kinds_drawn_from: ($kinds | split(" ")),
        fault_free_greedy_score: $baseline,
        score_ratio: (if $baseline then .greedy_score / $baseline else null end)}' "$tmp/chaos.json")
echo "$result"

failures=0
check() { jq -e "$1" <<<"$result" >/dev/null || { echo "FAIL: $2" >&2; failures=$((failures + 1)); }; }
check ".faults_total >= ($minutes / 4 | floor)" "fewer than one fault per 4 minutes"
check '.lost == 0' "acknowledged episodes lost"
check '.nonfinite_weights_seen == 0' "non-finite weights seen"
check '.poison_stored == 0' "a poison episode was stored"
check '.processes_stuck == 0' "a process is stuck"
check '.status_during_http_crowd.unanswered_in_2s == 0' "/status went unanswered during an HTTP crowd"
check '.score_ratio == null or .score_ratio >= 0.8' "the score is below 80% of the fault-free run's"
((failures == 0)) || exit 1
echo "chaos_test: passed"
