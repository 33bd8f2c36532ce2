#!/usr/bin/env bash
# deploy/local.sh keeps a run going without a person: on a small game it kills the replay
# server, the learner and the actor with SIGKILL, one after the other, and checks that
# local.sh restarts each on its ports, that the learner resumes from its checkpoint and goes on
# training, and that every log was appended to (two start marks), not truncated. Then Ctrl-C,
# as a terminal sends it (SIGINT to local.sh's whole process group), stops local.sh cleanly
# and in order: the actor sends everything it holds before the replay server even hears of
# the stop. Last, local.sh gives up on an actor that keeps dying.
#
#   tests/deploy/local_restart_test.sh REPO BUILD_DIR
set -euo pipefail
repo=${1:?usage: local_restart_test.sh REPO BUILD_DIR}
build_dir=${2:?usage: local_restart_test.sh REPO BUILD_DIR}
command -v jq >/dev/null || { echo "FAIL: no jq (deploy/setup.sh installs it)" >&2; exit 1; }
# shellcheck source=tests/deploy/local_run.sh
source "$(dirname "${BASH_SOURCE[0]}")/local_run.sh"
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"

# passed_updates N: true once the learner's update count (in $n) passes N; fails the test if
# local.sh exited.
passed_updates() {
  n=$(updates)
  [[ -n $n ]] && ((n > $1)) && return
  kill -0 "$local_pid" 2>/dev/null || fail "local.sh exited"
  return 1
}
# Waits until the learner's update count passes $1; prints it.
wait_updates() {
  local n
  poll_until 120 0.2 passed_updates "$1" || fail "the learner did not pass $1 updates"
  echo "$n"
}
# restarted PATTERN OLD_PID: true once a process matching PATTERN other than OLD_PID runs.
restarted() {
  local new
  new=$(service_pid "$1" || true)
  [[ -n $new && $new != "$2" ]]
}
# exited PID: true once process PID is gone.
exited() { ! kill -0 "$1" 2>/dev/null; }
# Kills service $1 (found by $2) with SIGKILL and waits until local.sh has started a new one.
kill_and_wait() {
  local name=$1 pattern=$2 old
  old=$(service_pid "$pattern") || true
  [[ -n $old ]] || fail "no $name process"
  kill -KILL "$old"
  poll_until 30 0.1 restarted "$pattern" "$old" || fail "local.sh did not restart $name"
  grep -q "$name exited with code 137; restarting" "$tmp/local.out" ||
    fail "local.sh did not say it restarts $name"
}

small="game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=2000"
small+=",replay.min_size_to_sample=100,learner.batch_size=16,learner.eval_interval=0"
small+=",learner.log_interval_s=1,learner.checkpoint_interval=20,actor.games_per_thread=16"
# In a process group of its own whose id is its pid, as a terminal's foreground job is: started
# with job control on (without it, a script's background job ignores SIGINT, and a Ctrl-C
# could not be sent it). The overrides in two --set flags, which add up: the learner's
# checkpoint interval, in the second, is what lets it resume below.
set -m
SKIP_SETUP=1 BUILD_DIR=$build_dir "$repo/deploy/local.sh" --run_dir "$run" \
  --set "${small%%,learner.*}" --set "learner.${small#*,learner.}" >"$tmp/local.out" 2>&1 &
local_pid=$!
set +m
poll_until 30 0.1 test -s "$run/http.port" || fail "no HTTP port"
http_port=$(cat "$run/http.port")

n=$(wait_updates 30)
kill_and_wait replay "replay_server --config .*--port_file $run/replay.port"
n=$(wait_updates "$n")  # trains on from the restarted replay server
kill_and_wait learner "learner --config .*--port_file $run/learner.port"
after=$(wait_updates 0)
[[ $(cat "$run/http.port") == "$http_port" ]] || fail "the learner came back on another HTTP port"
grep -q "resumed from $run/checkpoints at update" "$run/logs/learner.log" ||
  fail "the restarted learner did not resume from its checkpoint"
wait_updates "$after" >/dev/null
kill_and_wait actor-0 "actor/actor --learner 127.0.0.1:$(cat "$run/learner.port") "
for log in replay_server learner actor-0; do
  marks=$(grep -c "==== local.sh: starting" "$run/logs/$log.log")
  ((marks == 2)) || fail "$log.log has $marks start marks, want 2 (appended, not truncated)"
done
# The restarted actor acts again (once the resumed learner's slots take newcomers) and has
# episodes acknowledged: what the stop must not lose.
since_restart() { awk '/==== local.sh: starting/ { n = 0; delete kept } { kept[n++] = $0 }
                        END { for (i = 0; i < n; i++) print kept[i] }' "$1"; }
sent_since_restart() {
  since_restart "$run/logs/actor-0.log" | grep "sending episodes to the replay server" >/dev/null
}
poll_until 60 0.1 sent_since_restart || fail "the restarted actor sent no episodes"
sleep 1
# Ctrl-C: SIGINT to the whole foreground process group at once.
kill -INT -- "-$local_pid"
rc=0
wait "$local_pid" || rc=$?
local_pid=
((rc == 0)) || fail "local.sh exited $rc after Ctrl-C"
grep -q "local.sh: stopped" "$tmp/local.out" || fail "local.sh did not say it stopped"
stopped=$(grep "actor stopped: " "$run/logs/actor-0.log" | tail -1 || true)
[[ $stopped == *", 0 unsent"* ]] || fail "the actor did not send everything it held: $stopped"
# The replay server heard of the stop only after the actor had finished (log timestamps).
actor_done=$(sed -n 's/^\[\([^]]*\)\].*actor stopped: .*/\1/p' "$run/logs/actor-0.log" | tail -1)
replay_told=$(sed -n 's/^\[\([^]]*\)\].*signal received.*/\1/p' "$run/logs/replay_server.log" |
  tail -1)
[[ -n $actor_done && -n $replay_told ]] || fail "no stop lines in the actor's or replay's log"
[[ ! $replay_told < $actor_done ]] ||
  fail "the replay server stopped at $replay_told, before the actor finished at $actor_done"

# An actor that cannot start (its acknowledged-episodes log lies in a missing directory) dies
# at once every time: after its fifth exit within 10 minutes local.sh gives up, stops the
# others and exits non-zero, naming the log.
rm -rf "$run"
SKIP_SETUP=1 BUILD_DIR=$build_dir "$repo/deploy/local.sh" --run_dir "$run" \
  --set "$small" --set "actor.acknowledged_log=$tmp/no/such/dir/acknowledged.log" \
  >"$tmp/local.out" 2>&1 &
local_pid=$!
poll_until 120 0.2 exited "$local_pid" || fail "local.sh did not give up on an actor that keeps dying"
rc=0
wait "$local_pid" || rc=$?
local_pid=
((rc == 1)) || fail "local.sh exited $rc after giving up, want 1"
grep -q "actor-0 exited 5 times within 10 minutes (last exit code 1); giving up. See $run/logs/actor-0.log" \
  "$tmp/local.out" || fail "local.sh did not say it gave up, naming the log"
grep -q "actor.acknowledged_log: cannot open" "$run/logs/actor-0.log" ||
  fail "the actor's log does not say why it stopped"
marks=$(grep -c "==== local.sh: starting" "$run/logs/actor-0.log")
((marks == 5)) || fail "actor-0.log has $marks start marks, want 5"
echo "local restart: all checks passed (the learner resumed and trained on past $after updates;" \
  "local.sh gave up on an actor that kept dying)"
