#!/usr/bin/env bash
# The main job: trains on localhost with the three services as separate processes over gRPC:
# a replay_server, a learner and one or more actors. Builds first (deploy/setup.sh). Logs,
# metrics (metrics.jsonl, TensorBoard event files), checkpoints and the replay's checkpoint go
# under the run directory; starting again with the same run directory resumes. Prints the
# dashboard's URL (live charts, served by the learner) and a progress line; a service that dies
# is restarted on its ports (back-off 1 s doubling to 30 s; five deaths within 10 minutes end
# the run with a message) and its log is appended to, never truncated; Ctrl-C stops every
# process cleanly, in order (actors first, sending what they hold, then the learner and the
# replay server, writing their checkpoints). deploy/plot.sh RUN_DIR draws the curves of a run
# into a PNG.
#
#   deploy/local.sh [--config FILE] [--paper] [--run_dir DIR] [--actors N] [--set k=v,...]
#
#   --config FILE   run config (default: deploy/configs/sad_2p_cpu.textproto, 2-player SAD
#                   with a CPU-sized network)
#   --paper         the paper's settings: deploy/configs/sad_2p.textproto
#   --run_dir DIR   default: runs/<config name>
#   --actors N      actor processes (default 1)
#   --set k=v,...   overrides of the config for the learner and replay server (the actors
#                   get the learner's config); repeated --set flags add up
#   -h, --help      print this and exit
#
# Environment: SKIP_SETUP=1 skips deploy/setup.sh; BUILD_DIR (default build/) as for setup.sh.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}
# shellcheck source=deploy/lib.sh
source "$repo/deploy/lib.sh"
usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

config=$repo/deploy/configs/sad_2p_cpu.textproto
run_dir=
actors=1
overrides=
while (($#)); do
  case $1 in
    --config) config=$2; shift 2 ;;
    --paper) config=$repo/deploy/configs/sad_2p.textproto; shift ;;
    --run_dir) run_dir=$2; shift 2 ;;
    --actors) actors=$2; shift 2 ;;
    --set) overrides+=${overrides:+,}$2; shift 2 ;;
    --set=*) overrides+=${overrides:+,}${1#--set=}; shift ;;
    *) echo "local.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ -f $config ]] || { echo "local.sh: no config file $config" >&2; exit 2; }
[[ $actors =~ ^[1-9][0-9]*$ ]] || { echo "local.sh: --actors must be a positive number" >&2; exit 2; }
run_dir=${run_dir:-$repo/runs/$(basename "$config" .textproto)}

[[ ${SKIP_SETUP:-0} == 1 ]] || "$repo/deploy/setup.sh"

mkdir -p "$run_dir/logs"
run_dir=$(cd "$run_dir" && pwd)
logs=$run_dir/logs
rm -f "$run_dir"/*.port

# The services, by name: replay, learner, actor-0..N-1. Each is restarted when it dies, after
# a back-off (1 s doubling to 30 s); one that dies 5 times within 10 minutes ends the run.
# Logs are appended to, never truncated, with a line marking each start.
declare -A pid=() restarts=() backoff=() due=() history=()
names=(replay learner)
for ((i = 0; i < actors; i++)); do names+=("actor-$i"); done
replay_port=0 learner_port=0 http_port=0

stop() {
  local code=${1:-0}
  trap - INT TERM HUP
  echo
  echo "local.sh: stopping (actors first, then the learner and the replay server checkpoint)"
  for ((j = ${#names[@]} - 1; j >= 0; j--)); do
    local p=${pid[${names[j]}]:-}
    [[ -n $p ]] || continue
    kill -TERM "$p" 2>/dev/null || true
    wait "$p" 2>/dev/null || true
  done
  echo "local.sh: stopped; run directory $run_dir (start again with --run_dir to resume)"
  exit "$code"
}
# Ctrl-C in a terminal signals its whole foreground process group at once: had the services
# been in it, the replay server would stop while the actors still flush their queues. Each
# service runs in a session of its own (setsid: a background job of a script is no group
# leader, so setsid does not fork and $! stays the service's pid), so only this script gets
# the terminal's signals, and stop() ends the services in order. A closed terminal (SIGHUP)
# stops them too, as they no longer get its hang-up themselves.
trap stop INT TERM HUP

# The actors lease their exploration slots (of actor.num_actors) from the learner.
common_set="replay.checkpoint_path=$run_dir/replay.ckpt,actor.num_actors=$actors"
[[ -n $overrides ]] && common_set="$common_set,$overrides"

log_of() { [[ $1 == replay ]] && echo "$logs/replay_server.log" || echo "$logs/$1.log"; }

# Starts service $1 in the background, on the ports it had before when it is a restart.
start() {
  local name=$1 log
  log=$(log_of "$name")
  echo "==== local.sh: starting $name at $(date '+%F %T') ====" >>"$log"
  case $name in
    replay)
      rm -f "$run_dir/replay.port"
      setsid "$build_dir/replay_server/replay_server" --config "$config" \
        --listen "127.0.0.1:$replay_port" --port_file "$run_dir/replay.port" \
        --set "$common_set" >>"$log" 2>&1 & ;;
    learner)
      rm -f "$run_dir/learner.port" "$run_dir/http.port"
      setsid "$build_dir/learner/learner" --config "$config" --port_file "$run_dir/learner.port" \
        --http_port_file "$run_dir/http.port" \
        --set "$common_set,learner.listen_address=127.0.0.1:$learner_port,learner.http_address=127.0.0.1:$http_port,learner.replay_address=127.0.0.1:$replay_port,learner.run_dir=$run_dir,learner.checkpoint_dir=$run_dir/checkpoints" \
        >>"$log" 2>&1 & ;;
    actor-*)
      setsid "$build_dir/actor/actor" --learner "127.0.0.1:$learner_port" \
        --replay "127.0.0.1:$replay_port" >>"$log" 2>&1 & ;;
  esac
  pid[$name]=$!
}

# A service that exited: restart it after its back-off, or end the run.
exited() {
  local name=$1 code=0 now
  wait "${pid[$name]}" 2>/dev/null || code=$?
  pid[$name]=
  now=$(date +%s)
  if [[ $name == learner && $code == 0 ]]; then
    echo "local.sh: the learner finished (learner.max_updates)"
    stop 0
  fi
  # The exits of the last 10 minutes.
  local recent=()
  for t in ${history[$name]:-} "$now"; do ((now - t < 600)) && recent+=("$t"); done
  history[$name]="${recent[*]}"
  if ((${#recent[@]} >= 5)); then
    echo "local.sh: $name exited 5 times within 10 minutes (last exit code $code); giving up." \
      "See $(log_of "$name")" >&2
    stop 1
  fi
  local wait_s=$(( ${backoff[$name]:-0} * 2 ))
  ((wait_s >= 1)) || wait_s=1
  ((wait_s <= 30)) || wait_s=30
  backoff[$name]=$wait_s
  due[$name]=$((now + wait_s))
  restarts[$name]=$(( ${restarts[$name]:-0} + 1 ))
  echo "local.sh: $name exited with code $code; restarting it in ${backoff[$name]} s" \
    "(restart ${restarts[$name]}; log $(log_of "$name"))" >&2
}

start replay
replay_port=$(wait_port "$run_dir/replay.port" "${pid[replay]}" "$logs") || stop 1
start learner
learner_port=$(wait_port "$run_dir/learner.port" "${pid[learner]}" "$logs") || stop 1
http_port=$(wait_port "$run_dir/http.port" "${pid[learner]}" "$logs") || stop 1
for ((i = 0; i < actors; i++)); do start "actor-$i"; done

echo "local.sh: training $(basename "$config") in $run_dir"
echo "local.sh: dashboard http://127.0.0.1:$http_port/   (status /status, Prometheus /metrics)"
echo "local.sh: curves  deploy/plot.sh $run_dir   (a PNG; or tensorboard --logdir $run_dir)"
echo "local.sh: logs    $logs/   (Ctrl-C stops; a service that dies is restarted)"
next_progress=$(( $(date +%s) + 30 ))
while true; do
  sleep 1 &
  wait $! || true
  now=$(date +%s)
  for name in "${names[@]}"; do
    if [[ -n ${pid[$name]:-} ]]; then
      kill -0 "${pid[$name]}" 2>/dev/null || exited "$name"
    elif ((now >= ${due[$name]:-0})); then
      start "$name"
    fi
  done
  # A service that stayed up 10 minutes starts its back-off afresh.
  for name in "${names[@]}"; do
    last=${history[$name]:-}
    [[ -n $last && -n ${pid[$name]:-} ]] && ((now - ${last##* } > 600)) && backoff[$name]=0
  done
  ((now >= next_progress)) || continue
  next_progress=$((now + 30))
  progress=$(grep -h "learner: " "$logs/learner.log" | tail -1 | sed 's/.*learner: //' || true)
  evaluation=$(grep -h "evaluation at update" "$logs/learner.log" | tail -1 | sed 's/.*evaluation at/evaluation at/' || true)
  replay=$(grep -h "replay" "$logs/replay_server.log" | tail -1 | sed 's/^\[[^]]*\] \[[^]]*\] //' || true)
  echo "$(date +%T) ${progress:-waiting for the replay to fill}"
  [[ -n $evaluation ]] && echo "         $evaluation"
  [[ -n $replay ]] && echo "         $replay"
done
