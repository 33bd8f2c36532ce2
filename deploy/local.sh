#!/usr/bin/env bash
# The main job: trains on localhost with the three services as separate processes over gRPC:
# a replay_server, a learner and one or more actors. Builds first (deploy/setup.sh). Logs,
# metrics (metrics.jsonl, TensorBoard event files), checkpoints and the replay's checkpoint go
# under the run directory; starting again with the same run directory resumes. Prints the
# dashboard's URL (live charts, served by the learner) and a progress line; Ctrl-C stops every
# process cleanly (actors send what they hold, the learner and the replay server write their
# checkpoints). deploy/plot.sh RUN_DIR draws the curves of a run into a PNG.
#
#   deploy/local.sh [--config FILE] [--paper] [--run_dir DIR] [--actors N] [--set k=v,...]
#
#   --config FILE   run config (default: deploy/configs/sad_2p_cpu.textproto, 2-player SAD
#                   with a CPU-sized network)
#   --paper         the paper's settings: deploy/configs/sad_2p.textproto
#   --run_dir DIR   default: runs/<config name>
#   --actors N      actor processes (default 1)
#   --set k=v,...   overrides of the config for the learner and replay server (the actors
#                   get the learner's config)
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
    --set) overrides=$2; shift 2 ;;
    --set=*) overrides=${1#--set=}; shift ;;
    *) echo "local.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ -f $config ]] || { echo "local.sh: no config file $config" >&2; exit 2; }
[[ $actors =~ ^[1-9][0-9]*$ ]] || { echo "local.sh: --actors must be a positive number" >&2; exit 2; }
run_dir=${run_dir:-$repo/runs/$(basename "$config" .textproto)}

[[ ${SKIP_SETUP:-0} == 1 ]] || "$repo/deploy/setup.sh"

mkdir -p "$run_dir/logs"
run_dir=$(cd "$run_dir" && pwd)
rm -f "$run_dir"/*.port
pids=()
stop() {
  trap - INT TERM
  echo
  echo "local.sh: stopping (actors first, then the learner and the replay server checkpoint)"
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    kill -TERM "${pids[i]}" 2>/dev/null || true
    wait "${pids[i]}" 2>/dev/null || true
  done
  echo "local.sh: stopped; run directory $run_dir (start again with --run_dir to resume)"
  exit 0
}
trap stop INT TERM


# The actors lease their exploration slots (of actor.num_actors) from the learner.
common_set="replay.checkpoint_path=$run_dir/replay.ckpt,actor.num_actors=$actors"
[[ -n $overrides ]] && common_set="$common_set,$overrides"

"$build_dir/replay_server/replay_server" --config "$config" --listen 127.0.0.1:0 \
  --port_file "$run_dir/replay.port" --set "$common_set" >"$run_dir/logs/replay_server.log" 2>&1 &
pids+=($!)
replay_port=$(wait_port "$run_dir/replay.port" "${pids[0]}" "$run_dir/logs") || stop

"$build_dir/learner/learner" --config "$config" --port_file "$run_dir/learner.port" \
  --http_port_file "$run_dir/http.port" \
  --set "$common_set,learner.listen_address=127.0.0.1:0,learner.http_address=127.0.0.1:0,learner.replay_address=127.0.0.1:$replay_port,learner.run_dir=$run_dir,learner.checkpoint_dir=$run_dir/checkpoints" \
  >"$run_dir/logs/learner.log" 2>&1 &
pids+=($!)
learner_port=$(wait_port "$run_dir/learner.port" "${pids[1]}" "$run_dir/logs") || stop
http_port=$(wait_port "$run_dir/http.port" "${pids[1]}" "$run_dir/logs") || stop

for ((i = 0; i < actors; i++)); do
  "$build_dir/actor/actor" --learner "127.0.0.1:$learner_port" --replay "127.0.0.1:$replay_port" \
    >"$run_dir/logs/actor-$i.log" 2>&1 &
  pids+=($!)
done

echo "local.sh: training $(basename "$config") in $run_dir"
echo "local.sh: dashboard http://127.0.0.1:$http_port/   (status /status, Prometheus /metrics)"
echo "local.sh: curves  deploy/plot.sh $run_dir   (a PNG; or tensorboard --logdir $run_dir)"
echo "local.sh: logs    $run_dir/logs/   (Ctrl-C stops)"
while true; do
  sleep 30 &
  wait $! || true
  for pid in "${pids[@]}"; do
    kill -0 "$pid" 2>/dev/null || { echo "local.sh: a service exited; see $run_dir/logs" >&2; stop; }
  done
  progress=$(grep -h "learner: " "$run_dir/logs/learner.log" | tail -1 | sed 's/.*learner: //' || true)
  evaluation=$(grep -h "evaluation at update" "$run_dir/logs/learner.log" | tail -1 | sed 's/.*evaluation at/evaluation at/' || true)
  replay=$(grep -h "replay" "$run_dir/logs/replay_server.log" | tail -1 | sed 's/^\[[^]]*\] \[[^]]*\] //' || true)
  echo "$(date +%T) ${progress:-waiting for the replay to fill}"
  [[ -n $evaluation ]] && echo "         $evaluation"
  [[ -n $replay ]] && echo "         $replay"
done
