#!/usr/bin/env bash
# The network's bad days, across three "hosts" made of network namespaces, each pair joined by a
# link of its own (a veth pair, a /24 of 198.18.0.0/15 each, no route out):
#   replay   198.18.1.1 (to the actor), 198.18.2.1 (to the learner)   deploy/run_replay_server.sh
#   learner  198.18.2.2 (to the replay), 198.18.3.1 (to the actor)    deploy/run_learner.sh
#   actor    198.18.1.2 (to the replay), 198.18.3.2 (to the learner)  deploy/run_actor.sh
# with TLS and tokens. Each link (actor-replay, actor-learner, learner-replay) is cut for
# CUT_S seconds (default 60, longer than the actor's 30 s lease) twice: by taking it down, and
# by silently dropping every packet on it (nftables in both namespaces: a half-open connection,
# no reset, no error), then healed. After each heal the run must go on by itself within 30 s:
# the actor's episodes acknowledged again (actor-replay), the actor on newer weights and seen by
# the learner again (actor-learner), the learner training again (learner-replay); the logs must
# say what happened. At the end every service stops on SIGTERM within its grace period (no
# process hangs) and every episode the actor saw acknowledged is in the replay with the content
# it sent (actor.acknowledged_log against replay_server --list_episodes).
#
#   tests/deploy/partition_test.sh [REPO [BUILD_DIR]]
#   CUT_S=N shortens the cuts; LINKS="learner-replay" and HOW="drop" pick some of them.
#
# Label slow (about 11 minutes with 60 s cuts). Needs root, iproute2, nsenter and nftables
# (deploy/setup.sh installs it); skipped (77) without them, failing instead under CI=true.
set -euo pipefail
repo=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
build_dir=${2:-$repo/build}
cut_s=${CUT_S:-60}
heal_s=30
for binary in replay_server/replay_server learner/learner actor/actor; do
  [[ -x $build_dir/$binary ]] || { echo "FAIL: no $build_dir/$binary" >&2; exit 1; }
done
# shellcheck source=tests/deploy/netns.sh
source "$(dirname "${BASH_SOURCE[0]}")/netns.sh"
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"
command -v nft >/dev/null || skip "needs nftables (nft; deploy/setup.sh installs it)"

# The links: name -> "hostA addressA hostB addressB".
declare -A link=(
  [actor-replay]="actor 198.18.1.2 replay 198.18.1.1"
  [learner-replay]="learner 198.18.2.2 replay 198.18.2.1"
  [actor-learner]="actor 198.18.3.2 learner 198.18.3.1"
)
declare -A device=([actor-replay]=ar [learner-replay]=lr [actor-learner]=al)
network() {
  local h name a aa b ba
  for h in replay learner actor; do netns_add "$tag-$h" || return; done
  for name in "${!link[@]}"; do
    read -r a aa b ba <<<"${link[$name]}"
    ip link add "$tag-${device[$name]}a" netns "$tag-$a" type veth \
      peer name "$tag-${device[$name]}b" netns "$tag-$b" || return
    in_ns "$a" ip link set dev "$tag-${device[$name]}a" name "${device[$name]}" || return
    in_ns "$b" ip link set dev "$tag-${device[$name]}b" name "${device[$name]}" || return
    in_ns "$a" ip addr add "$aa/24" dev "${device[$name]}" || return
    in_ns "$b" ip addr add "$ba/24" dev "${device[$name]}" || return
    in_ns "$a" ip link set dev "${device[$name]}" up || return
    in_ns "$b" ip link set dev "${device[$name]}" up || return
  done
  # A table of this test in each namespace, for the silent cuts.
  for h in replay learner actor; do
    in_ns "$h" nft add table inet partition || return
    in_ns "$h" nft add chain inet partition in '{ type filter hook input priority 0; }' || return
    in_ns "$h" nft add chain inet partition out '{ type filter hook output priority 0; }' ||
      return
  done
}
network 2>"$tmp/network.err" || skip "cannot build the test network here: $(tail -n 1 "$tmp/network.err")"

# cut NAME down|drop, heal NAME down|drop.
cut() {
  local a aa b ba
  read -r a aa b ba <<<"${link[$1]}"
  if [[ $2 == down ]]; then
    in_ns "$a" ip link set dev "${device[$1]}" down
  else
    # Both directions, at both ends: nothing passes, nothing is refused.
    in_ns "$a" nft add rule inet partition out ip daddr "$ba" drop
    in_ns "$a" nft add rule inet partition in ip saddr "$ba" drop
    in_ns "$b" nft add rule inet partition out ip daddr "$aa" drop
    in_ns "$b" nft add rule inet partition in ip saddr "$aa" drop
  fi
}
heal() {
  local a aa b ba h
  read -r a aa b ba <<<"${link[$1]}"
  if [[ $2 == down ]]; then
    in_ns "$a" ip link set dev "${device[$1]}" up
  else
    for h in "$a" "$b"; do
      in_ns "$h" nft flush chain inet partition in
      in_ns "$h" nft flush chain inet partition out
    done
  fi
}

"$repo/deploy/make_certs.sh" "$tmp/secrets" --host 198.18.1.1 --host 198.18.2.1 \
  --host 198.18.3.1 >/dev/null
mkdir "$tmp/actor-secrets"
cp "$tmp/secrets/ca.pem" "$tmp/secrets/actor.token" "$tmp/actor-secrets/"

config=$repo/deploy/configs/sad_2p_cpu.textproto
set="game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=262144"
set+=",replay.min_size_to_sample=64,learner.batch_size=16"
# The rate limiter at 4 samples per insert: the actor inserts what the learner samples, so the
# replay does not fill (every acknowledged episode is still held at the end) and the actor
# leaves the learner its share of the cores.
set+=",replay.samples_per_insert=4"
set+=",learner.eval_interval=0,learner.publish_interval=5,learner.log_interval_s=5"
set+=",actor.log_interval_s=5,actor.games_per_thread=8,actor.threads=1"
set+=",replay.checkpoint_path=$tmp/replay.ckpt,actor.acknowledged_log=$tmp/acknowledged.log"
export SKIP_SETUP=1 BUILD_DIR=$build_dir

in_ns_bg replay "$repo/deploy/run_replay_server.sh" --config "$config" --listen "0.0.0.0:7100" \
  --secrets "$tmp/secrets" --set "$set" >"$tmp/replay.log" 2>&1
in_ns_bg learner "$repo/deploy/run_learner.sh" --config "$config" --listen "0.0.0.0:7200" \
  --http "127.0.0.1:7280" --replay "198.18.2.1:7100" --run_dir "$tmp/run" \
  --secrets "$tmp/secrets" --set "$set" >"$tmp/learner.log" 2>&1
in_ns_bg actor "$repo/deploy/run_actor.sh" --learner "198.18.3.1:7200" \
  --replay "198.18.1.1:7100" --secrets "$tmp/actor-secrets" --actor_id actor \
  >"$tmp/actor.log" 2>&1

viewer=$(cat "$tmp/secrets/viewer.token")
status() {
  in_ns learner curl -sf --max-time 5 --cacert "$tmp/secrets/ca.pem" \
    -H "Authorization: Bearer $viewer" "https://127.0.0.1:7280/status" 2>/dev/null || true
}
# The three signs of life, each a number that grows while its link works.
acknowledged() { wc -l <"$tmp/acknowledged.log" 2>/dev/null || echo 0; }
updates() { status | jq -r '.updates // 0' 2>/dev/null || echo 0; }
# The weights version the learner says the actor holds, seen within the last 5 s; 0 otherwise.
actor_version() {
  status | jq -r '[.actors[] | select(.actor_id == "actor" and .seconds_ago < 5)
                   | .weights_version | tonumber] | max // 0' 2>/dev/null || echo 0
}
alive() {
  local pid
  for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null || fail "a service exited"; done
}
# past SIGN BEYOND: true once sign SIGN is past BEYOND; fails the test if a service exited.
past() {
  local now
  now=$($1)
  ((${now:-0} > $2)) && return 0
  alive
  return 1
}
# grows SIGN BEYOND SECONDS: true once sign SIGN grows past BEYOND within SECONDS.
grows() { poll_until "$3" 0.5 past "$1" "$2"; }

grows updates 20 120 || fail "the learner did not start training: $(status)"
grows acknowledged 0 30 || fail "no episode acknowledged"
grows actor_version 0 60 || fail "the actor holds no weights of the learner's"
echo "partition: running (updates $(updates), acknowledged $(acknowledged))"

# Which sign a link carries, and what its cut must leave in which log.
declare -A sign=([actor-replay]=acknowledged [learner-replay]=updates [actor-learner]=actor_version)
declare -A said=(
  [actor-replay]="actor.log:insert stream to 198.18.1.1:7100 broke"
  [learner-replay]="learner.log:sample stream ended"
  [actor-learner]="actor.log:no new weights from the learner"
)
for how in ${HOW:-down drop}; do
  for name in ${LINKS:-actor-replay learner-replay actor-learner}; do
    before=$(${sign[$name]})
    log=${said[$name]%%:*} text=${said[$name]#*:}
    lines_before=$(wc -l <"$tmp/$log")
    cut "$name" "$how"
    echo "partition: $name cut ($how) for $cut_s s"
    sleep "$cut_s"
    alive
    at_heal=$(${sign[$name]})
    heal "$name" "$how"
    start=$SECONDS
    grows "${sign[$name]}" "$at_heal" "$heal_s" ||
      fail "$name ($how): ${sign[$name]} stayed at $(${sign[$name]}) for $heal_s s after healing"
    # (grep reads everything: with -q it would stop at the first match, tail would get
    # SIGPIPE, and pipefail would call the pipeline failed.)
    tail -n "+$((lines_before + 1))" "$tmp/$log" | grep -- "$text" >/dev/null ||
      fail "$name ($how): $log does not say \"$text\" about the cut: $(tail -n "+$((lines_before + 1))" "$tmp/$log" | command cut -c1-160 | tail -n 8)"
    echo "partition: $name healed ($how): ${sign[$name]} $before before, $at_heal at the heal," \
      "growing again after $((SECONDS - start)) s"
  done
done

# No process hangs: each stops on SIGTERM within its grace period (the manifests': actor 30 s,
# learner 2 minutes, replay 5 minutes), actor first.
exited() { ! kill -0 "$1" 2>/dev/null; }
stop_within() {
  local pid=$1 seconds=$2 name=$3
  kill -TERM -- "-$pid"
  poll_until "$seconds" 0.2 exited "$pid" || fail "$name did not stop within $seconds s of SIGTERM"
  wait "$pid" 2>/dev/null || true
}
stop_within "${pids[2]}" 30 actor
stop_within "${pids[1]}" 120 learner
stop_within "${pids[0]}" 300 replay
grep -q "actor stopped: " "$tmp/actor.log" || fail "the actor did not say it stopped"
pids=()

# Nothing acknowledged is lost, nothing changed.
"$build_dir/replay_server/replay_server" --config "$config" --list_episodes --set "$set" \
  >"$tmp/held" 2>"$tmp/list.log" || fail "replay_server --list_episodes failed"
awk '{print $2, $3, $4, $6}' "$tmp/held" | sort -u >"$tmp/held_ids"
sort -u "$tmp/acknowledged.log" >"$tmp/acknowledged"
missing=$(comm -23 "$tmp/acknowledged" "$tmp/held_ids" | wc -l)
((missing == 0)) || fail "$missing acknowledged episodes are not in the replay as sent"
echo "partition: all checks passed ($(wc -l <"$tmp/acknowledged") episodes acknowledged, all held)"
