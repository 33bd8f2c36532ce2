#!/usr/bin/env bash
# Starts the learner alone, in the foreground: one service of a run whose replay server and
# actors may be on other machines. Runs deploy/setup.sh first (installs what is missing,
# builds) unless SKIP_SETUP=1, then execs the learner, so SIGTERM / SIGINT reach it: it stops
# after a final checkpoint. It waits for the replay server while that is unreachable.
#
#   deploy/run_learner.sh [--config FILE] [--listen HOST:PORT] [--http HOST:PORT]
#                         [--replay HOST:PORT] [--run_dir DIR] [--checkpoint_dir DIR] [ARGS...]
#
#   --config FILE          run config (default: deploy/configs/sad_2p_cpu.textproto,
#                          the CPU profile, as deploy/local.sh; the paper's: sad_2p.textproto)
#   --listen HOST:PORT     gRPC address actors fetch weights from (learner.listen_address,
#                          default 127.0.0.1:7200); 0.0.0.0:7200 accepts other machines,
#                          and then needs --secrets DIR (or --insecure)
#   --secrets DIR          TLS and tokens (deploy/make_certs.sh): served on gRPC and HTTPS,
#                          and the learner's token for the replay server
#   --insecure             allow non-loopback addresses without them (a network you trust)
#   --http HOST:PORT       HTTP: the dashboard at /, /status, /metrics and /history
#                          (learner.http_address, default 127.0.0.1:7280)
#   --replay HOST:PORT     the replay server (learner.replay_address; default: the config's
#                          replay.listen_address)
#   --run_dir DIR          metrics and TensorBoard files (learner.run_dir); checkpoints go to
#                          DIR/checkpoints unless --checkpoint_dir says otherwise
#   --checkpoint_dir DIR   checkpoints (learner.checkpoint_dir); a learner started on a
#                          directory with checkpoints resumes from the newest
#   ARGS                   passed on to the learner, e.g. --set learner.device=cuda or
#                          --port_file PATH (several --set add up)
#   -h, --help             print this and exit
#
# Without --run_dir / --checkpoint_dir the config's values hold (empty: none written).
# Relative paths are relative to the current directory.
# Environment: SKIP_SETUP=1 skips deploy/setup.sh; BUILD_DIR (default build/) as for setup.sh.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}

usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "run_learner: $*" >&2; exit 2; }
# --help before anything else, so it never installs or builds.
for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

config=$repo/deploy/configs/sad_2p_cpu.textproto
run_dir=
checkpoint_dir=
overrides=()  # --set values and the flags that set config fields, passed on as one --set
args=()
while (($#)); do
  case $1 in
    --config|--listen|--http|--replay|--run_dir|--checkpoint_dir|--set)
      (($# >= 2)) || die "$1 needs a value" ;;&
    --config) config=$2; shift 2 ;;
    --config=*) config=${1#*=}; shift ;;
    --listen) overrides+=("learner.listen_address=$2"); shift 2 ;;
    --listen=*) overrides+=("learner.listen_address=${1#*=}"); shift ;;
    --http) overrides+=("learner.http_address=$2"); shift 2 ;;
    --http=*) overrides+=("learner.http_address=${1#*=}"); shift ;;
    --replay) overrides+=("learner.replay_address=$2"); shift 2 ;;
    --replay=*) overrides+=("learner.replay_address=${1#*=}"); shift ;;
    --run_dir) run_dir=$2; shift 2 ;;
    --run_dir=*) run_dir=${1#*=}; shift ;;
    --checkpoint_dir) checkpoint_dir=$2; shift 2 ;;
    --checkpoint_dir=*) checkpoint_dir=${1#*=}; shift ;;
    --set) [[ -z $2 ]] || overrides+=("$2"); shift 2 ;;
    --set=*) [[ -z ${1#*=} ]] || overrides+=("${1#*=}"); shift ;;
    *) args+=("$1"); shift ;;
  esac
done
[[ -f $config ]] || die "no config file $config"
if [[ -n $run_dir ]]; then
  overrides=("learner.run_dir=$run_dir" "${overrides[@]}")
  checkpoint_dir=${checkpoint_dir:-$run_dir/checkpoints}
fi
if [[ -n $checkpoint_dir ]]; then
  overrides=("learner.checkpoint_dir=$checkpoint_dir" "${overrides[@]}")
fi
if ((${#overrides[@]})); then
  args+=("--set=$(IFS=,; echo "${overrides[*]}")")
fi

[[ ${SKIP_SETUP:-0} == 1 ]] || "$repo/deploy/setup.sh"
binary=$build_dir/learner/learner
[[ -x $binary ]] || die "no $binary (run deploy/setup.sh)"
exec "$binary" --config="$config" "${args[@]}"
