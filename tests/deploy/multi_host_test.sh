#!/usr/bin/env bash
# The run across three "hosts" on one machine: network namespaces made by this test, joined by
# a bridge in a fourth, with addresses of the benchmarking range 198.18.0.0/15 and no route out.
#   server  198.18.0.1   deploy/run_replay_server.sh and deploy/run_learner.sh
#   actor1  198.18.0.2   deploy/run_actor.sh
#   actor2  198.18.0.3   deploy/run_actor.sh
# with TLS and tokens from deploy/make_certs.sh (the actors get only ca.pem and actor.token).
# Checks: a server refuses a non-loopback address without --secrets; both actors lease
# distinct slots, their episodes are acknowledged by the replay server, both pick up new
# weights versions, and the learner's /status (over HTTPS, with the viewer token) lists both;
# a plain client and a wrong token are refused, and a learner with the actor's token cannot
# sample. Every namespace (and with it every link) is
# removed at the end, also on failure.
#
#   tests/deploy/multi_host_test.sh [REPO [BUILD_DIR]]
#
# Needs root, iproute2 and nsenter (CI has them); exits 77 (ctest: skipped) saying why without
# them, or where network namespaces cannot be made; with CI=true in the environment it fails
# instead. Everything enters a namespace with
# `nsenter --net`: `ip netns exec` and `ip -n` also remount / and /sys, which fails in a chroot
# (as in ../shared/tools/fresh-machine-check).
set -euo pipefail
repo=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
build_dir=${2:-$repo/build}

for binary in replay_server/replay_server learner/learner actor/actor; do
  [[ -x $build_dir/$binary ]] || { echo "FAIL: no $build_dir/$binary" >&2; exit 1; }
done
# shellcheck source=tests/deploy/netns.sh
source "$(dirname "${BASH_SOURCE[0]}")/netns.sh"
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"

net=$tag-net
hosts=(server actor1 actor2)
declare -A address=([server]=198.18.0.1 [actor1]=198.18.0.2 [actor2]=198.18.0.3)

# The network: a bridge in its own namespace, one veth pair per host. A machine that cannot
# build it (no namespaces, no veth or bridge support) skips the test, naming the step.
network() {
  netns_add "$net" || return
  netns_run "$net" ip link add br0 type bridge || return
  netns_run "$net" ip link set br0 up || return
  local i h
  for i in "${!hosts[@]}"; do
    h=${hosts[i]}
    netns_add "$tag-$h" || return
    ip link add "$tag-v$i" netns "$tag-$h" type veth peer name "p$i" netns "$net" || return
    netns_run "$net" ip link set "p$i" master br0 up || return
    netns_run "$tag-$h" ip link set "$tag-v$i" name eth0 || return
    netns_run "$tag-$h" ip addr add "${address[$h]}/24" dev eth0 || return
    netns_run "$tag-$h" ip link set eth0 up || return
  done
}
network 2>"$tmp/network.err" || skip "cannot build the test network here: $(tail -n 1 "$tmp/network.err")"
# No route out: each namespace knows only its /24.
for h in "${hosts[@]}"; do
  if netns_run "$tag-$h" ip route | grep -q default; then fail "$h has a default route"; fi
done

# Secrets: the servers get the whole directory, the actors only what an actor needs.
"$repo/deploy/make_certs.sh" "$tmp/secrets" --host 198.18.0.1 >/dev/null
mkdir "$tmp/actor-secrets"
cp "$tmp/secrets/ca.pem" "$tmp/secrets/actor.token" "$tmp/actor-secrets/"

server=198.18.0.1
config=$repo/deploy/configs/sad_2p_cpu.textproto
set="game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=4096"
set+=",replay.min_size_to_sample=64,replay.samples_per_insert=0,learner.batch_size=16"
set+=",learner.eval_interval=0,learner.publish_interval=5,actor.num_actors=2"
set+=",actor.log_interval_s=2,actor.games_per_thread=8,actor.threads=1"
export SKIP_SETUP=1 BUILD_DIR=$build_dir

# Off loopback, a service without --secrets (or --insecure) refuses to start.
rc=0
in_ns server "$repo/deploy/run_replay_server.sh" --config "$config" --listen "$server:7100" \
  --set "$set" >"$tmp/refused.log" 2>&1 || rc=$?
((rc != 0)) || fail "the replay server started on $server without --secrets"
grep -q -- "--secrets" "$tmp/refused.log" || fail "the refusal does not say what to do"

in_ns_bg server "$repo/deploy/run_replay_server.sh" --config "$config" --listen "$server:7100" \
  --secrets "$tmp/secrets" --set "$set" >"$tmp/replay.log" 2>&1
in_ns_bg server "$repo/deploy/run_learner.sh" --config "$config" --listen "$server:7200" \
  --http "$server:7280" --replay "$server:7100" --run_dir "$tmp/run" \
  --secrets "$tmp/secrets" --set "$set" >"$tmp/learner.log" 2>&1
for h in actor1 actor2; do
  in_ns_bg "$h" "$repo/deploy/run_actor.sh" --learner "$server:7200" --replay "$server:7100" \
    --secrets "$tmp/actor-secrets" --actor_id "$h" >"$tmp/$h.log" 2>&1
done

viewer=$(cat "$tmp/secrets/viewer.token")
status() {
  in_ns actor1 curl -sf --max-time 5 --cacert "$tmp/secrets/ca.pem" \
    -H "Authorization: Bearer $viewer" "https://$server:7280/status"
}
# Both actors listed, in distinct leased slots, holding weights newer than the first (v0); the
# status in $json.
both_actors_listed() {
  local pid
  json=$(status 2>/dev/null || true)
  if [[ -n $json ]] && jq -e '
      [.actors[] | select((.weights_version | tonumber) > 0)] as $a
      | ($a | length) == 2 and ([$a[].actor_index] | sort) == [0, 1]' <<<"$json" >/dev/null; then
    return 0
  fi
  for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null || fail "a service exited"; done
  return 1
}
json=
poll_until 180 1 both_actors_listed ||
  fail "the learner's /status does not list both actors with new weights: ${json:-none}"
jq -c '[.actors[] | {actor_id, actor_index, weights_version}]' <<<"$json"

# Both actors' episodes were acknowledged by the replay server.
# acked_on HOST: true once HOST's log counts an acknowledged episode (the count in $acked).
acked_on() {
  acked=$( (grep -o 'acknowledged [0-9]*' "$tmp/$1.log" || true) | tail -1 | awk '{print $2}')
  ((${acked:-0} > 0))
}
for h in actor1 actor2; do
  acked=0
  poll_until 60 1 acked_on "$h" || fail "no episode of $h was acknowledged"
  grep -q "leased actor slot" "$tmp/$h.log" || fail "$h did not lease a slot"
  echo "$h: ${acked} episodes acknowledged"
done

# Refusals: no token (401), the actor's token (403: actors read no status), a plain HTTP
# client, a plain gRPC actor, a wrong token.
code=$(in_ns actor2 curl -s -o /dev/null -w '%{http_code}' --max-time 5 \
  --cacert "$tmp/secrets/ca.pem" "https://$server:7280/status" || true)
[[ $code == 401 ]] || fail "/status without a token answered $code, want 401"
for path in status metrics history; do
  code=$(in_ns actor2 curl -s -o /dev/null -w '%{http_code}' --max-time 5 \
    --cacert "$tmp/secrets/ca.pem" -H "Authorization: Bearer $(cat "$tmp/secrets/actor.token")" \
    "https://$server:7280/$path" || true)
  [[ $code == 403 ]] || fail "/$path with the actor's token answered $code, want 403"
done
if in_ns actor2 curl -sf --max-time 5 "http://$server:7280/status" >/dev/null 2>&1; then
  fail "/status answered plain HTTP"
fi
mkdir "$tmp/wrong"
cp "$tmp/secrets/ca.pem" "$tmp/wrong/"
printf 'not-the-actor-token-0123456789\n' >"$tmp/wrong/actor.token"
rc=0
in_ns actor2 timeout 60 "$build_dir/actor/actor" --learner "$server:7200" --replay "$server:7100" \
  --secrets "$tmp/wrong" >"$tmp/wrong-token.log" 2>&1 || rc=$?
((rc != 0 && rc != 124)) || fail "an actor with a wrong token did not stop with an error (rc $rc)"
grep -q "refuses this actor: wrong token" "$tmp/wrong-token.log" ||
  fail "the wrong token's error is unclear: $(tail -n 3 "$tmp/wrong-token.log")"
# A plain actor keeps waiting, and its waiting line names --secrets: waited for (45 s at most,
# for a loaded machine; it comes after the first failed call, within seconds here), then the
# actor is stopped.
in_ns_bg actor2 "$build_dir/actor/actor" --learner "$server:7200" --replay "$server:7100" \
  >"$tmp/plain.log" 2>&1
plain=$!
# The waiting line, or the actor gone (checked below).
said_or_gone() { grep -q "needs --secrets" "$tmp/plain.log" || ! kill -0 "$plain" 2>/dev/null; }
poll_until 45 0.5 said_or_gone || true  # both checked below
kill -0 "$plain" 2>/dev/null || fail "a plain actor did not keep waiting: $(tail -n 3 "$tmp/plain.log")"
grep -q "needs --secrets" "$tmp/plain.log" ||
  fail "a plain actor's waiting line does not name --secrets: $(tail -n 2 "$tmp/plain.log")"
kill -TERM -- "-$plain" 2>/dev/null || true

# A learner holding another role's token as its own may not sample: it stops, saying so.
mkdir "$tmp/not-learner"
cp "$tmp/secrets/"*.* "$tmp/not-learner/"
cp "$tmp/secrets/actor.token" "$tmp/not-learner/learner.token"
rc=0
in_ns server timeout 60 "$repo/deploy/run_learner.sh" --config "$config" --listen "$server:7201" \
  --http "$server:7281" --replay "$server:7100" --secrets "$tmp/not-learner" --set "$set" \
  >"$tmp/not-learner.log" 2>&1 || rc=$?
((rc != 0 && rc != 124)) || fail "a learner with the actor's token did not stop (rc $rc)"
grep -q "refuses this learner: .*needs the learner token, not the actor token" \
  "$tmp/not-learner.log" || fail "the learner's refusal is unclear: $(tail -n 2 "$tmp/not-learner.log")"

# The dashboard over HTTPS with the viewer token in its address: it loads the data with it,
# then takes it out of the address (the page says so only once location.hash is empty).
browser=$(command -v chromium || command -v chromium-browser || true)
if [[ -n $browser ]]; then
  in_ns actor1 timeout 120 "$browser" --headless=new --no-sandbox --disable-gpu \
    --disable-dev-shm-usage --no-first-run --user-data-dir="$tmp/profile" \
    --ignore-certificate-errors --virtual-time-budget=10000 \
    --dump-dom "https://$server:7280/#token=$viewer" >"$tmp/dom.html" 2>"$tmp/chromium.err" ||
    fail "chromium --dump-dom of the dashboard failed: $(tail -n 3 "$tmp/chromium.err")"
  grep -q 'updates: ' "$tmp/dom.html" || fail "the dashboard shows no status with the token"
  grep -q 'with a token, kept out of the address' "$tmp/dom.html" ||
    fail "the dashboard did not take the token out of its address"
elif [[ ${CI:-} == true ]]; then
  fail "no chromium (deploy/setup.sh installs it)"
fi

echo "multi-host: all checks passed"
