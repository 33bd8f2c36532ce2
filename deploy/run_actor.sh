#!/usr/bin/env bash
# Starts one actor process, in the foreground, on this machine: it gets the run config and the
# weights from the learner and sends its episodes to the replay server, both possibly on other
# machines. Runs deploy/setup.sh first (installs what is missing, builds) unless SKIP_SETUP=1,
# then execs the actor, so SIGTERM / SIGINT reach it.
#
#   deploy/run_actor.sh --learner HOST:PORT --replay HOST:PORT [ARGS...]
#
#   --learner HOST:PORT  the learner's gRPC address (its learner.listen_address)
#   --replay HOST:PORT   the replay server's address (its replay.listen_address)
#   --secrets DIR        ca.pem and actor.token (deploy/make_certs.sh): TLS to both services
#   ARGS                 passed on to the actor: --threads N, --games_per_thread K,
#                        --device cpu|cuda, --actor_index I --num_actors M (default: a
#                        slot leased from the learner), --actor_id NAME
#                        (build/actor/actor --help lists them all)
#   -h, --help           print this and exit
#
# Environment: SKIP_SETUP=1 skips deploy/setup.sh; BUILD_DIR (default build/) as for setup.sh.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}

usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "run_actor: $*" >&2; exit 2; }
# --help before anything else, so it never installs or builds.
for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

# The actor parses its own flags; this only checks the two it cannot run without.
have_learner=0
have_replay=0
for ((i = 1; i <= $#; i++)); do
  case ${!i} in
    --learner=?*) have_learner=1 ;;
    --replay=?*) have_replay=1 ;;
    --learner|--replay)
      j=$((i + 1))
      if ((j > $#)) || [[ -z ${!j} ]]; then die "${!i} needs HOST:PORT"; fi
      if [[ ${!i} == --learner ]]; then have_learner=1; else have_replay=1; fi ;;
  esac
done
((have_learner && have_replay)) || { usage >&2; die "--learner and --replay are required"; }

[[ ${SKIP_SETUP:-0} == 1 ]] || "$repo/deploy/setup.sh"
binary=$build_dir/actor/actor
[[ -x $binary ]] || die "no $binary (run deploy/setup.sh)"
exec "$binary" "$@"
