#!/usr/bin/env bash
# Starts the replay server alone, in the foreground: one service of a run whose learner and
# actors may be on other machines. Runs deploy/setup.sh first (installs what is missing,
# builds) unless SKIP_SETUP=1, then execs the server, so SIGTERM / SIGINT reach it: it stops
# after a final checkpoint.
#
#   deploy/run_replay_server.sh [--config FILE] [--listen HOST:PORT] [--checkpoint PATH] [ARGS...]
#
#   --config FILE       run config (default: deploy/configs/sad_2p_cpu.textproto,
#                       the CPU profile, as deploy/local.sh; the paper's: sad_2p.textproto)
#   --listen HOST:PORT  address to serve on (default: the config's replay.listen_address,
#                       127.0.0.1:7100); 0.0.0.0:7100 accepts actors from other machines,
#                       and then needs --secrets DIR (or --insecure)
#   --secrets DIR       TLS certificate and tokens (deploy/make_certs.sh); checked on every call
#   --insecure          allow a non-loopback address without them (a network you trust)
#   --checkpoint PATH   checkpoint file (default: the config's replay.checkpoint_path; a
#                       relative path is relative to the current directory)
#   ARGS                passed on to replay_server, e.g. --set replay.capacity=131072 or
#                       --port_file PATH (several --set add up)
#   -h, --help          print this and exit
#
# Environment: SKIP_SETUP=1 skips deploy/setup.sh; BUILD_DIR (default build/) as for setup.sh.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}

usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "run_replay_server: $*" >&2; exit 2; }
# --help before anything else, so it never installs or builds.
for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

config=$repo/deploy/configs/sad_2p_cpu.textproto
overrides=()  # --set values and the flags that set config fields, passed on as one --set
args=()
while (($#)); do
  case $1 in
    --config|--listen|--checkpoint|--set) (($# >= 2)) || die "$1 needs a value" ;;&
    --config) config=$2; shift 2 ;;
    --config=*) config=${1#*=}; shift ;;
    --listen) args+=("--listen=$2"); shift 2 ;;
    --checkpoint) overrides+=("replay.checkpoint_path=$2"); shift 2 ;;
    --checkpoint=*) overrides+=("replay.checkpoint_path=${1#*=}"); shift ;;
    --set) [[ -z $2 ]] || overrides+=("$2"); shift 2 ;;
    --set=*) [[ -z ${1#*=} ]] || overrides+=("${1#*=}"); shift ;;
    *) args+=("$1"); shift ;;
  esac
done
[[ -f $config ]] || die "no config file $config"
if ((${#overrides[@]})); then
  args+=("--set=$(IFS=,; echo "${overrides[*]}")")
fi

[[ ${SKIP_SETUP:-0} == 1 ]] || "$repo/deploy/setup.sh"
binary=$build_dir/replay_server/replay_server
[[ -x $binary ]] || die "no $binary (run deploy/setup.sh)"
exec "$binary" --config="$config" "${args[@]}"
