#!/usr/bin/env bash
# actor_host_bench: what an actor host's layout costs, measured on this machine with the real
# services (deploy/local.sh: a replay_server, a learner training, actors). The same acting work
# (T threads of actor.games_per_thread games in all) laid out two ways:
#   processes: T actor processes of 1 thread each, every one pulling every weights version;
#   threads:   1 actor process of T threads, pulling each version once for all its threads.
# For each layout, after the learner has published its first versions, it samples the learner's
# /status twice, --seconds apart, and prints one JSON line: layout, processes, threads,
# seconds, updates and weights_versions (published in the window: one every
# learner.publish_interval updates, 10 here), weights_pulls, pulls_per_version,
# weights_mb_per_s (served by the learner), actor_steps_per_s (all actors, as they report it),
# learner_updates_per_s and actor_rss_mb (all actor processes, at the end).
#
#   bench/actor_host_bench.sh [--seconds S] [--threads T] [--config FILE] [--set k=v,...]
#
#   --seconds S    the measured window per layout (default 60)
#   --threads T    acting threads in all (default 2, this machine's cores)
#   --config FILE  run config (default deploy/configs/sad_2p_cpu.textproto)
#   --set k=v,...  overrides for every service
#   -h, --help     print this and exit
#
# Needs a build (deploy/setup.sh) and jq. Environment: BUILD_DIR (default build/).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
seconds=60 threads=2 config=$repo/deploy/configs/sad_2p_cpu.textproto overrides=
publish=10  # learner.publish_interval: a version every 10 updates
while (($#)); do
  case $1 in
    -h | --help) usage; exit 0 ;;
    --seconds) seconds=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --config) config=$2; shift 2 ;;
    --set) overrides+=${overrides:+,}$2; shift 2 ;;
    *) echo "actor_host_bench: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ $seconds =~ ^[1-9][0-9]*$ ]] || { echo "actor_host_bench: --seconds must be a positive number" >&2; exit 2; }
[[ $threads =~ ^[1-9][0-9]*$ && $threads -ge 2 ]] || {
  echo "actor_host_bench: --threads must be at least 2 (one layout has that many processes)" >&2
  exit 2
}
command -v jq >/dev/null || { echo "actor_host_bench: needs jq (apt-get install jq)" >&2; exit 2; }

# The scratch directory $tmp, local.sh stopped on exit (cleanup), and learner_status (the
# learner's /status of the run in $run), as the tests that drive local.sh have them.
# shellcheck source=tests/deploy/local_run.sh
source "$repo/tests/deploy/local_run.sh"
field() { jq -r "($1) // 0 | tonumber" <<<"$2"; }

measure() {
  local layout=$1 processes=$2 per_process=$3
  run=$tmp/$layout
  SKIP_SETUP=1 "$repo/deploy/local.sh" --config "$config" --run_dir "$run" \
    --actors "$processes" \
    --set "actor.threads=$per_process,learner.publish_interval=$publish${overrides:+,$overrides}" \
    >"$tmp/$layout.out" 2>&1 &
  local_pid=$!
  # Warm: every actor reporting and weights past version 2 (training has started).
  local s0= ok=0
  for _ in $(seq 1 600); do
    s0=$(learner_status)
    if [[ -n $s0 ]] && jq -e --argjson n "$processes" \
        '(.weights_version | tonumber) >= 2 and ([.actors[] | select(.steps_per_s > 0)] | length) == $n' \
        <<<"$s0" >/dev/null 2>&1; then
      ok=1
      break
    fi
    kill -0 "$local_pid" 2>/dev/null || break
    sleep 1
  done
  ((ok)) || { echo "actor_host_bench: $layout never warmed up; its output:" >&2; tail -20 "$tmp/$layout.out" >&2; exit 1; }
  local t0 t1 s1 steps=0 samples=0
  t0=$(date +%s.%N)
  for ((i = 0; i < seconds; i += 5)); do
    sleep 5
    s1=$(learner_status)
    steps=$(jq -r --argjson s "$steps" '$s + (.actor_steps_per_s // 0)' <<<"$s1")
    samples=$((samples + 1))
  done
  t1=$(date +%s.%N)
  local rss=0 p
  for p in $(pgrep -f -- "actor/actor --learner 127.0.0.1:" || true); do
    rss=$((rss + $(awk '/^VmRSS/ {print $2}' "/proc/$p/status" 2>/dev/null || echo 0)))
  done
  local versions pulls bytes updates
  # Versions are update counts: one is published every $publish updates.
  versions=$((($(field .weights_version "$s1") - $(field .weights_version "$s0")) / publish))
  pulls=$(($(field .weights_pulls "$s1") - $(field .weights_pulls "$s0")))
  bytes=$(($(field .weights_bytes_served "$s1") - $(field .weights_bytes_served "$s0")))
  updates=$(($(field .updates "$s1") - $(field .updates "$s0")))
  jq -cn --arg layout "$layout" --argjson processes "$processes" --argjson threads "$threads" \
    --argjson window "$(awk -v a="$t0" -v b="$t1" 'BEGIN {print b - a}')" --argjson versions "$versions" \
    --argjson pulls "$pulls" --argjson bytes "$bytes" --argjson updates "$updates" \
    --argjson steps "$steps" --argjson samples "$samples" --argjson rss "$rss" '{
      layout: $layout, processes: $processes, threads: $threads, seconds: ($window * 10 | round / 10),
      weights_versions: $versions, weights_pulls: $pulls,
      pulls_per_version: (if $versions > 0 then ($pulls / $versions * 100 | round / 100) else null end),
      weights_mb_per_s: ($bytes / $window / 1e6 * 100 | round / 100),
      actor_steps_per_s: ($steps / $samples | round),
      updates: $updates, learner_updates_per_s: ($updates / $window * 100 | round / 100),
      actor_rss_mb: ($rss / 1024 | round)}'
  kill -TERM "$local_pid" 2>/dev/null || true
  wait "$local_pid" 2>/dev/null || true
  local_pid=
}

measure processes "$threads" 1
measure threads 1 "$threads"
