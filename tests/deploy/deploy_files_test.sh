#!/usr/bin/env bash
# Checks the deploy files: deploy/run_{replay_server,learner,actor}.sh, deploy/local.sh,
# deploy/plot.sh, deploy/matrix_table.sh and deploy/play.sh parse (bash -n) and answer --help with their usage and exit 0 without installing or building
# anything; deploy/docker/docker-compose.yml is valid for docker-compose (v1.29, Debian 12),
# needs no environment variable set, and keeps the actor service scalable.
#
#   tests/deploy/deploy_files_test.sh [REPO]    # REPO: the checkout (default: this one)
#
# Exits 77 (ctest: skipped) when docker-compose is not installed (deploy/setup.sh installs it).
set -euo pipefail
repo=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

failures=0
# A failure, with at most the first 400 characters of the output that shows it.
fail() { local m=$*; echo "FAIL: ${m:0:400}" >&2; failures=$((failures + 1)); }

# --help must not run deploy/setup.sh: with these stand-ins first on PATH, any install or build
# step leaves a marker, and the build directory it would configure must not appear.
mkdir "$tmp/bin"
for tool in cmake apt-get sudo dpkg-query ninja; do
  printf '#!/bin/sh\ntouch "%s/setup-ran"\nexit 1\n' "$tmp" >"$tmp/bin/$tool"
  chmod +x "$tmp/bin/$tool"
done
for name in run_replay_server run_learner run_actor local plot matrix_table play; do
  script=$repo/deploy/$name.sh
  [[ -x $script ]] || { fail "$script missing or not executable"; continue; }
  bash -n "$script" || fail "$name.sh: bash -n"
  for flag in --help -h; do
    rc=0
    out=$(env -u SKIP_SETUP PATH="$tmp/bin:$PATH" BUILD_DIR="$tmp/build-$name" \
          "$script" --config /nonexistent "$flag" 2>&1) || rc=$?
    ((rc == 0)) || fail "$name.sh $flag: exit $rc: $out"
    [[ $out == *"deploy/$name.sh "* ]] || fail "$name.sh $flag: no usage line in: $out"
    [[ $out != *'#'* ]] || fail "$name.sh $flag: usage keeps comment marks: $out"
  done
  [[ ! -e $tmp/setup-ran && ! -e $tmp/build-$name ]] || fail "$name.sh --help ran deploy/setup.sh"
done
# The actor cannot start without both addresses; the script says so before building.
rc=0
out=$(env -u SKIP_SETUP PATH="$tmp/bin:$PATH" BUILD_DIR="$tmp/build-actor" \
      "$repo/deploy/run_actor.sh" --learner 127.0.0.1:7200 2>&1) || rc=$?
if ((rc != 2)) || [[ $out != *"--replay"* ]]; then
  fail "run_actor.sh without --replay: exit $rc: $out"
fi
[[ ! -e $tmp/setup-ran ]] || fail "run_actor.sh ran deploy/setup.sh with a missing flag"

if ! command -v docker-compose >/dev/null; then
  echo "SKIP: docker-compose is not installed (deploy/setup.sh installs it)"
  ((failures == 0)) || exit 1
  exit 77
fi
compose=$repo/deploy/docker/docker-compose.yml
# An empty environment (and no .env beside the file): every interpolation needs a default,
# which docker-compose reports as a warning, not an error, so stderr must be empty too.
compose_cmd=(env -i PATH="$PATH" HOME="$tmp" docker-compose -f "$compose")
rc=0
"${compose_cmd[@]}" config -q >"$tmp/out" 2>"$tmp/err" || rc=$?
if ((rc != 0)); then
  fail "docker-compose config -q: exit $rc: $(cat "$tmp/err")"
  exit 1  # nothing below can be checked
fi
[[ ! -s $tmp/err ]] || fail "docker-compose config -q warns: $(cat "$tmp/err")"

services=$("${compose_cmd[@]}" config --services 2>/dev/null | sort | tr '\n' ' ')
[[ $services == "actor learner replay " ]] || fail "services are '$services', want actor learner replay"
volumes=$("${compose_cmd[@]}" config --volumes 2>/dev/null | sort | tr '\n' ' ')
[[ $volumes == "learner-data replay-data " ]] || fail "volumes are '$volumes'"

# The resolved file, service by service (docker-compose prints services at two spaces).
"${compose_cmd[@]}" config >"$tmp/resolved.yml" 2>/dev/null
service_block() { awk -v s="  $1:" '$0 == s {on = 1; next} /^  [^ ]/ || /^[^ ]/ {on = 0} on' \
  "$tmp/resolved.yml"; }
actor=$(service_block actor)
[[ -n $actor ]] || fail "no actor service in the resolved file"
[[ $actor != *container_name* ]] || fail "actor has a container_name: it cannot be scaled"
[[ $actor != *"ports:"* ]] || fail "actor publishes host ports: it cannot be scaled"
for want in --learner=learner:7200 --replay=replay:7100 --secrets=/secrets; do
  [[ $actor == *"$want"* ]] || fail "actor command lacks $want"
done
[[ $actor != *--actor_index* ]] || fail "actor command names an --actor_index: scaled ones lease"
# An actor machine's secrets are the CA's certificate and its token: only those two files,
# read-only; and no service mounts the whole directory (where the CA's key might lie) or a key
# of the CA.
mounts=$(grep -o -- '- [^ ]*:/secrets[^ ]*' <<<"$actor" | sed 's/^- [^ ]*:\(\/secrets[^ ]*\)$/\1/' | sort |
         tr '\n' ' ')
[[ $mounts == "/secrets/actor.token:ro /secrets/ca.pem:ro " ]] ||
  fail "actor mounts '$mounts', want only /secrets/ca.pem and /secrets/actor.token, read-only"
grep -qE -- '- [^ ]*:/secrets(:ro)?$' "$tmp/resolved.yml" &&
  fail "a service mounts the whole secrets directory"
grep -q 'ca\.key' "$tmp/resolved.yml" && fail "a service mounts the CA's key"
for service in replay learner; do
  block=$(service_block "$service")
  [[ $block == *"--config=deploy/configs/sad_2p_cpu.textproto"* ]] ||
    fail "$service: default config is not deploy/configs/sad_2p_cpu.textproto (local.sh's)"
  [[ $block == *stop_grace_period* ]] || fail "$service: no stop_grace_period for its checkpoint"
  [[ $block == *"restart:"* ]] || fail "$service: no restart policy"
  [[ $block == *--secrets=/secrets* ]] || fail "$service: no --secrets (it listens on 0.0.0.0)"
done
learner=$(service_block learner)
# docker-compose 1.29 prints the short form, HOST_IP:PUBLISHED:TARGET/tcp.
[[ $learner == *"- 127.0.0.1:7280:7280"* ]] ||
  fail "learner HTTP 7280 is not published on 127.0.0.1 only (by default)"
[[ $learner == *"actor.num_actors=1"* ]] || fail "learner does not set actor.num_actors"
env -i PATH="$PATH" HOME="$tmp" HANABI_ACTORS=4 docker-compose -f "$compose" config 2>/dev/null |
  grep -q -- --set=actor.num_actors=4 || fail "HANABI_ACTORS does not set actor.num_actors"
# The config file comes from HANABI_CONFIG when set.
env -i PATH="$PATH" HOME="$tmp" HANABI_CONFIG=deploy/configs/vdn_2p.textproto \
  docker-compose -f "$compose" config 2>/dev/null | grep -- --config=deploy/configs/vdn_2p.textproto >/dev/null ||
  fail "HANABI_CONFIG does not choose the config"
# Every config the compose file can name by default must exist in the image's sources.
[[ -f $repo/deploy/configs/sad_2p_cpu.textproto ]] || fail "deploy/configs/sad_2p_cpu.textproto missing"
# deploy/run_*.sh default to local.sh's config (the CPU profile), as compose does.
local_default=$(sed -n 's|^config=\$repo/||p' "$repo/deploy/local.sh")
[[ $local_default == deploy/configs/sad_2p_cpu.textproto ]] ||
  fail "local.sh's default config is $local_default"
for name in run_replay_server run_learner; do
  default=$(sed -n 's|^config=\$repo/||p' "$repo/deploy/$name.sh")
  [[ $default == "$local_default" ]] || fail "$name.sh defaults to $default, local.sh to $local_default"
done

if ((failures)); then
  echo "$failures check(s) failed" >&2
  exit 1
fi
echo "deploy files: all checks passed"
