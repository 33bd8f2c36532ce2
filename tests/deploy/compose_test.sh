#!/usr/bin/env bash
# The compose file, really up: builds the image (deploy/docker/Dockerfile) on a local Docker
# engine, makes the secrets outside the build context, and runs the compose commands of
# docs/running.md with the replay server, the learner and 4 actors over TLS on a small config.
# Checks:
#   - the image, built with BuildKit while the build context holds a secrets directory and a
#     stray key and token (as a user's checkout may): no key, no token, no build tree, no .git
#     (by name, and the stray token's and the actor token's contents nowhere in its layers);
#     its services run as uid 10001; its size and build time are printed (docs/benchmarks.md's
#     figures);
#   - an actor container holds only ca.pem and actor.token in /secrets;
#   - /status over HTTPS (viewer token) lists 4 actors in 4 distinct slots; updates rise;
#   - a SIGKILL of the replay server's process inside its container is healed by the restart
#     policy, and every episode an actor saw acknowledged is in the replay afterwards
#     (actor.acknowledged_log against replay_server --list_episodes on the replay's volume);
#   - `stop` then `up` resumes the learner from its volume (updates continue from the
#     checkpoint);
#   - `down -v` leaves no container, network or volume of the project.
# Every container, network, volume and image it made is removed at the end, also on failure
# (KEEP_IMAGE=1 keeps the image and its build cache, for a faster rerun; the base image
# debian:12-slim is set-up, not the test's, and stays).
#
#   tests/deploy/compose_test.sh [REPO]
#
# Needs root (it starts dockerd when none answers: tests/deploy/dockerd.sh, with its networks
# inside 198.18.0.0/15) and a Debian mirror (the image installs its packages from it; where no
# image registry is reachable, deploy/docker/base_image.sh makes debian:12-slim). Installs
# docker.io, docker-compose and debootstrap through deploy/setup.sh (WITH_DOCKER=1). Takes
# 20-40 minutes on 2 cores, most of it the image build. Label `slow`.
set -euo pipefail
repo=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
[[ $(id -u) == 0 ]] || { echo "SKIP: needs root (dockerd, debootstrap)"; exit 77; }
WITH_DOCKER=1 SKIP_BUILD=1 "$repo/deploy/setup.sh" >/dev/null
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"
# shellcheck source=tests/deploy/dockerd.sh
source "$(dirname "${BASH_SOURCE[0]}")/dockerd.sh"
ensure_dockerd
"$repo/deploy/docker/base_image.sh"

tmp=$(mktemp -d)
project=hanabi-compose-test-$$
export HANABI_IMAGE=hanabi-sad:compose-test-$$
compose=(docker-compose -p "$project" -f "$repo/deploy/docker/docker-compose.yml")
failures=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }
die() { echo "FAIL: $*" >&2; exit 1; }
dangling_before=$("$DOCKER" images -q -f dangling=true | sort -u)
cleanup() {
  local rc=$?
  if ((rc != 0 || failures)); then
    "${compose[@]}" logs --no-color --tail 30 >"$tmp/compose.log" 2>&1 || true
    echo "compose_test: the services' last log lines:" >&2
    cat "$tmp/compose.log" >&2
  fi
  "${compose[@]}" down -v --remove-orphans >/dev/null 2>&1 || true
  if [[ ${KEEP_IMAGE:-0} != 1 ]]; then
    "$DOCKER" rmi -f "$HANABI_IMAGE" >/dev/null 2>&1 || true
    # The build stage's layers, dangling once the runtime stage is tagged.
    comm -13 <(echo "$dangling_before") <("$DOCKER" images -q -f dangling=true | sort -u) |
      xargs -r "$DOCKER" rmi -f >/dev/null 2>&1 || true
  fi
  rm -rf "$tmp" "${in_context:-}"
  rm -f "${stray_token:-}"
}
trap cleanup EXIT

# Secrets inside the build context before the build, where a user's checkout may hold them:
# a secrets directory (make_certs.sh --in_build_context, which checks .dockerignore leaves it
# out), a stray key and a stray token elsewhere. None may reach the image.
in_context=$repo/deploy/configs/compose-test-$$
stray_token=$repo/compose-test-$$.token
mkdir -p "$in_context"
"$repo/deploy/make_certs.sh" --in_build_context "$in_context/secrets" >/dev/null
openssl rand -hex 32 >"$in_context/stray.key"
stray=$(openssl rand -hex 24)
echo "$stray" >"$stray_token"
context_token=$(cat "$in_context/secrets/actor.token")

# The image, timed.
start=$(date +%s)
DOCKER_BUILDKIT=1 "$DOCKER" build -q --force-rm -f "$repo/deploy/docker/Dockerfile" -t "$HANABI_IMAGE" "$repo" \
  >"$tmp/build.log" 2>&1 || { tail -40 "$tmp/build.log" >&2; die "the image does not build"; }
build_s=$(($(date +%s) - start))
size=$("$DOCKER" image inspect -f '{{.Size}}' "$HANABI_IMAGE")
echo "compose_test: image built in ${build_s} s, $((size / 1000000)) MB"

# Nothing secret and nothing of the build in it, and the services' user.
# Keys, tokens and build trees anywhere; sources and objects in the project's directory (Debian's
# runtime packages may hold a static library or two of their own).
found=$("$DOCKER" run --rm --user 0 --entrypoint find "$HANABI_IMAGE" / -xdev \
  \( -name '*.key' -o -name '*.token' -o -name '*.csr' -o -name .git -o -name CMakeCache.txt \
     -o -name CMakeFiles -o -name build.ninja -o -name secrets \) -print)
found+=$("$DOCKER" run --rm --user 0 --entrypoint find "$HANABI_IMAGE" /opt/hanabi-sad \
  \( -name '*.o' -o -name '*.a' -o -name '*.cc' -o -name '*.h' -o -name '*.proto' \) -print)
[[ -z $found ]] || fail "the image holds what it must not: $(echo "$found" | head -5 | tr '\n' ' ')"
# And by content, in every layer (docker save's layers are plain tar).
"$DOCKER" save "$HANABI_IMAGE" >"$tmp/image.tar"
for secret in "$stray" "$context_token"; do
  ! grep -aqF "$secret" "$tmp/image.tar" || fail "a secret of the build context is in the image's layers"
done
rm -f "$tmp/image.tar"
[[ -z $("$DOCKER" run --rm --entrypoint sh "$HANABI_IMAGE" -c 'command -v g++ c++ cmake || true') ]] ||
  fail "the runtime image holds a compiler or cmake"
uid=$("$DOCKER" run --rm --entrypoint id "$HANABI_IMAGE" -u)
[[ $uid == 10001 ]] || fail "the image runs as uid $uid, want 10001"

# Secrets outside the build context, readable by the image's group (docs/running.md's commands).
secrets=$tmp/secrets
"$repo/deploy/make_certs.sh" "$secrets" >/dev/null
chgrp 10001 "$secrets"/*.* && chmod g+r "$secrets"/*.*
[[ $(stat -c %a "$secrets/ca") == 700 && $(stat -c %a "$secrets/ca/ca.key") == 600 ]] ||
  fail "the CA's key is not kept apart (ca/ 0700, ca/ca.key 0600)"
viewer=$(cat "$secrets/viewer.token")

port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
# A small run: the CPU profile (the compose default) on the smallest game and network, a replay
# large enough that nothing is evicted during the test, checkpoints often.
small="game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=65536"
small+=",replay.min_size_to_sample=64,learner.batch_size=16,replay.checkpoint_interval_s=5"
export HANABI_SECRETS=$secrets HANABI_ACTORS=4 HANABI_HTTP_PORT=$port
export HANABI_REPLAY_SET=$small
export HANABI_LEARNER_SET="$small,learner.checkpoint_interval=20,learner.eval_interval=0,learner.publish_interval=10,actor.games_per_thread=8,actor.log_interval_s=5,actor.acknowledged_log=/tmp/acknowledged.log"
"${compose[@]}" up -d --scale actor=4 >"$tmp/up.log" 2>&1 || { cat "$tmp/up.log" >&2; die "compose up failed"; }

status() {
  curl -sf --max-time 5 --cacert "$secrets/ca.pem" -H "Authorization: Bearer $viewer" \
    "https://localhost:$port/status"
}
# status_holds JQ: true once the status JSON (kept in $json) satisfies the jq expression.
status_holds() {
  json=$(status 2>/dev/null || true)
  [[ -n $json ]] && jq -e "$1" <<<"$json" >/dev/null
}
# wait_status JQ SECONDS: the status JSON once the jq expression holds, else fails.
wait_status() {
  local json=
  poll_until "$2" 1 status_holds "$1" && { echo "$json"; return 0; }
  echo "compose_test: timed out on $1; last status: ${json:-none}" >&2
  return 1
}
updates() { jq '.updates | tonumber' <<<"$1"; }

json=$(wait_status '[.actors[] | select(.actor_index >= 0)] | length == 4 and
                    ([.[].actor_index] | unique | length) == 4' 300) ||
  die "/status does not list 4 actors in 4 distinct slots"
jq -c '[.actors[] | {actor_id, actor_index}]' <<<"$json"
json=$(wait_status '(.updates | tonumber) > 0' 300) || die "the learner does not train"
first=$(updates "$json")
json=$(wait_status "(.updates | tonumber) > $first" 120) || die "the learner's updates do not rise"
echo "compose_test: 4 actors in 4 slots, updates $first -> $(updates "$json")"

# An actor container holds the CA's certificate and its token, nothing else of the secrets.
for c in $("${compose[@]}" ps -q actor); do
  held=$("$DOCKER" exec "$c" ls /secrets | sort | tr '\n' ' ')
  [[ $held == "actor.token ca.pem " ]] || fail "an actor container's /secrets holds: $held"
done

# SIGKILL of the replay server's process inside its container (docker kill would count as a
# manual stop, which restart policies do not undo). Under the compose init (PID 1 in the
# container) the service is init's child.
replay=$("${compose[@]}" ps -q replay)
init_pid=$("$DOCKER" inspect -f '{{.State.Pid}}' "$replay")
server_pid=$(pgrep -P "$init_pid" | head -1)
[[ -n $server_pid ]] || die "no replay server process under the container's init"
restarts=$("$DOCKER" inspect -f '{{.RestartCount}}' "$replay")
kill -KILL "$server_pid"
restarted_once() {
  [[ $("$DOCKER" inspect -f '{{.RestartCount}} {{.State.Running}}' "$replay") == "$((restarts + 1)) true" ]]
}
poll_until 120 1 restarted_once || die "the restart policy did not restart the killed replay server"
before=$(updates "$(status)")
json=$(wait_status "(.updates | tonumber) > $before + 20" 300) ||
  die "training does not go on after the replay server's restart"
# (Logs into a file first: grep -q ending a pipe early would fail it under pipefail.)
"${compose[@]}" logs --no-color replay >"$tmp/replay.log" 2>&1 || true
grep -q "restored" "$tmp/replay.log" ||
  fail "the restarted replay server's log says nothing of restoring: $(tail -5 "$tmp/replay.log")"
echo "compose_test: the killed replay server was restarted; updates go on ($(updates "$json"))"

# stop, then up: the learner resumes from the checkpoint on its volume.
"${compose[@]}" stop >"$tmp/stop.log" 2>&1 || { cat "$tmp/stop.log" >&2; die "compose stop failed"; }
"${compose[@]}" logs --no-color learner >"$tmp/learner.log" 2>&1 || true
stopped_at=$( (grep -o 'checkpoint at update [0-9]\+' "$tmp/learner.log" || true) | tail -1 |
             grep -o '[0-9]\+$' || true)
# The acknowledged episodes, from every actor container (kept while stopped).
: >"$tmp/acknowledged.all"
for c in $("${compose[@]}" ps -q actor); do
  "$DOCKER" cp "$c:/tmp/acknowledged.log" "$tmp/ack.$c" 2>/dev/null && cat "$tmp/ack.$c" >>"$tmp/acknowledged.all"
done
sort -u "$tmp/acknowledged.all" >"$tmp/acknowledged"
acknowledged=$(wc -l <"$tmp/acknowledged")
((acknowledged > 0)) || fail "no actor logged an acknowledged episode"
"${compose[@]}" run --rm --no-deps --entrypoint build/replay_server/replay_server replay \
  --config deploy/configs/sad_2p_cpu.textproto --list_episodes \
  --set "replay.checkpoint_path=/data/replay/replay.ckpt,$small" >"$tmp/held" 2>"$tmp/list.err" ||
  { cat "$tmp/list.err" >&2; fail "replay_server --list_episodes on the replay's volume failed"; }
# The listing: key actor_id incarnation sequence priority digest; the log: actor_id
# incarnation sequence digest.
awk '{print $2, $3, $4, $6}' "$tmp/held" | sort -u >"$tmp/held_ids"
missing=$(comm -23 "$tmp/acknowledged" "$tmp/held_ids" | wc -l)
echo "compose_test: $acknowledged episodes acknowledged, $(wc -l <"$tmp/held") held, $missing missing or changed"
((missing == 0)) || fail "$missing acknowledged episodes are not in the replay: $(comm -23 "$tmp/acknowledged" "$tmp/held_ids" | head -3 | tr '\n' ';')"

"${compose[@]}" up -d --scale actor=4 >"$tmp/up2.log" 2>&1 || { cat "$tmp/up2.log" >&2; die "the second compose up failed"; }
json=$(wait_status '(.updates | tonumber) > 0' 300) || die "the learner does not answer after up"
resumed=$(updates "$json")
((resumed >= ${stopped_at:-1})) ||
  fail "the learner restarted at $resumed updates, not from its checkpoint (${stopped_at:-none})"
"${compose[@]}" logs --no-color learner >"$tmp/learner.log" 2>&1 || true
grep -q "resumed from" "$tmp/learner.log" ||
  fail "the learner's log does not say it resumed from a checkpoint"
echo "compose_test: after stop and up the learner resumed at $resumed updates (checkpoint ${stopped_at:-?})"

# down -v: nothing of the project is left.
"${compose[@]}" down -v >"$tmp/down.log" 2>&1 || { cat "$tmp/down.log" >&2; fail "compose down -v failed"; }
label=com.docker.compose.project=$project
left="$("$DOCKER" ps -aq -f "label=$label")$("$DOCKER" network ls -q -f "label=$label")$("$DOCKER" volume ls -q -f "label=$label")"
[[ -z $left ]] || fail "down -v left containers, networks or volumes: $left"

((failures == 0)) || die "$failures checks failed"
echo "compose_test: all checks passed"
