#!/usr/bin/env bash
# Play Hanabi with a trained agent in your browser: serves the play page (build/play/play) on
# 127.0.0.1 and prints its address. You hold one seat; the agent plays every other one. Runs
# deploy/setup.sh first (installs what is missing, builds) unless SKIP_SETUP=1, then execs play,
# so SIGTERM / SIGINT (Ctrl-C) stop it; the game in progress is kept and resumed next time.
#
#   deploy/play.sh [CHECKPOINT] [--seat N] [--seed S] [--games_dir DIR] [ARGS...]
#
#   CHECKPOINT        the agent: a checkpoint file or directory (its newest), default
#                     runs/sad_2p_cpu/checkpoints (deploy/local.sh's run); or a reference
#                     agent (.pthw), imported first with import_reference into
#                     GAMES_DIR/agents/NAME.pt
#   --seat N          your seat (default 0: you move first)
#   --seed S          the first game's deal (default: a random one per game, shown on the page)
#   --games_dir DIR   where games are saved (default play-games/)
#   --secrets DIR     HTTPS, and the page wants the viewer token (DIR/viewer.token): open
#                     the address play prints with the token in place of VIEWER_TOKEN
#   ARGS              passed on to play, e.g. --http_address 127.0.0.1:0 --port_file F
#   -h, --help        print this and exit
#
# Environment: SKIP_SETUP=1 skips deploy/setup.sh; BUILD_DIR (default build/) as for setup.sh.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}

usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "play: $*" >&2; exit 2; }
for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

checkpoint=$repo/runs/sad_2p_cpu/checkpoints
if (($#)) && [[ $1 != -* ]]; then
  checkpoint=$1
  shift
fi
games_dir=play-games
args=()
while (($#)); do
  case $1 in
    --games_dir) (($# >= 2)) || die "$1 needs a value"; games_dir=$2; shift 2 ;;
    --games_dir=*) games_dir=${1#*=}; shift ;;
    *) args+=("$1"); shift ;;
  esac
done
[[ -e $checkpoint ]] || die "no agent at $checkpoint: give a checkpoint (deploy/local.sh trains one) or a .pthw"

[[ ${SKIP_SETUP:-0} == 1 ]] || "$repo/deploy/setup.sh"
[[ -x $build_dir/play/play ]] || die "no $build_dir/play/play (run deploy/setup.sh)"
if [[ $checkpoint == *.pthw ]]; then
  imported=$games_dir/agents/$(basename "$checkpoint" .pthw).pt
  mkdir -p "$(dirname "$imported")"
  [[ -f $imported ]] || "$build_dir/learner/import_reference" "$checkpoint" "$imported"
  checkpoint=$imported
fi
exec "$build_dir/play/play" --checkpoint="$checkpoint" --games_dir="$games_dir" "${args[@]}"
