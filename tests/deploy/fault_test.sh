#!/usr/bin/env bash
# The fault test (label integration, in the default run; about 2 minutes): a short
# deploy/local.sh run in which the replay server, the learner and the actor are each killed
# with SIGKILL once, in a random order at random moments (random update counts between 10% and
# 85% of the run; the seed is printed, FAULT_SEED=N repeats it). Then:
#   - local.sh restarted each, and the run finished by itself (learner.max_updates);
#   - the replay holds every episode the actor saw acknowledged, with the content it sent:
#     each line of actor.acknowledged_log (identity and digest, written as acknowledgements
#     arrive, so it survives the actor's own SIGKILL) is in what replay_server --list_episodes
#     restores (checkpoint + log), digest and all;
#   - the learner's final checkpoint evaluates.
#
#   tests/deploy/fault_test.sh REPO BUILD_DIR
set -euo pipefail
repo=${1:?usage: fault_test.sh REPO BUILD_DIR}
build_dir=${2:?usage: fault_test.sh REPO BUILD_DIR}
command -v jq >/dev/null || { echo "FAIL: no jq (deploy/setup.sh installs it)" >&2; exit 1; }
# shellcheck source=tests/deploy/local_run.sh
source "$(dirname "${BASH_SOURCE[0]}")/local_run.sh"
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"

seed=${FAULT_SEED:-$(( $(date +%s%N) % 1000000 ))}
RANDOM=$seed
echo "fault_test: seed $seed (FAULT_SEED=$seed repeats this order and these moments)"

max_updates=${FAULT_UPDATES:-600}
capacity=131072
config=$repo/deploy/configs/sad_2p_cpu.textproto
small="game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=$capacity"
small+=",replay.min_size_to_sample=200,learner.batch_size=16,learner.eval_interval=0"
small+=",learner.log_interval_s=1,learner.checkpoint_interval=100,learner.max_updates=$max_updates"
small+=",actor.games_per_thread=16,actor.acknowledged_log=$run/acknowledged.log"

pattern_of() {
  case $1 in
    replay) echo "replay_server --config .*--port_file $run/replay.port" ;;
    learner) echo "learner --config .*--port_file $run/learner.port" ;;
    actor-0) echo "actor/actor --learner 127.0.0.1:$(cat "$run/learner.port") " ;;
  esac
}

# restarted NAME OLD_PID: true once a process of NAME other than OLD_PID runs.
restarted() {
  local new
  new=$(service_pid "$(pattern_of "$1")" || true)
  [[ -n $new && $new != "$2" ]]
}
# exited PID: true once process PID is gone.
exited() { ! kill -0 "$1" 2>/dev/null; }

mkdir -p "$run"
SKIP_SETUP=1 BUILD_DIR=$build_dir "$repo/deploy/local.sh" --config "$config" --run_dir "$run" \
  --set "$small" >"$tmp/local.out" 2>&1 &
local_pid=$!

# Three distinct moments in updates, and a random order of the three services.
moments=()
while ((${#moments[@]} < 3)); do
  m=$(( max_updates * (10 + RANDOM % 76) / 100 ))
  [[ " ${moments[*]} " == *" $m "* ]] || moments+=("$m")
done
mapfile -t moments < <(printf '%s\n' "${moments[@]}" | sort -n)
# (Drawn here, not in a pipeline: bash reseeds RANDOM in subshells.)
order=(replay learner actor-0)
for i in 2 1; do
  j=$((RANDOM % (i + 1)))
  t=${order[i]}; order[i]=${order[j]}; order[j]=$t
done

for i in 0 1 2; do
  name=${order[i]} at=${moments[i]}
  while true; do
    kill -0 "$local_pid" 2>/dev/null || fail "local.sh exited before $name was killed"
    n=$(updates)
    [[ -n $n ]] && ((n >= at)) && break
    sleep 0.2
  done
  old=$(service_pid "$(pattern_of "$name")") || true
  [[ -n $old ]] || fail "no $name process"
  kill -KILL "$old"
  echo "fault_test: SIGKILL $name (pid $old) at update $n"
  poll_until 60 0.1 restarted "$name" "$old" || fail "local.sh did not restart $name"
done

# The run ends by itself at max_updates.
rc=0
poll_until 360 0.2 exited "$local_pid" || fail "the run did not finish within 6 minutes of the last kill"
wait "$local_pid" || rc=$?
local_pid=
((rc == 0)) || fail "local.sh exited $rc"
grep -q "the learner finished" "$tmp/local.out" || fail "local.sh did not say the learner finished"
for name in replay learner actor-0; do
  grep -q "$name exited with code 137; restarting" "$tmp/local.out" ||
    fail "local.sh did not restart $name after its SIGKILL"
done

# Every acknowledged episode is held.
[[ -s $run/acknowledged.log ]] || fail "the actor logged no acknowledged episode"
sort -u "$run/acknowledged.log" >"$tmp/acknowledged"
acknowledged=$(wc -l <"$tmp/acknowledged")
((acknowledged < capacity)) || fail "$acknowledged episodes overflow the replay's $capacity; the check needs no eviction"
"$build_dir/replay_server/replay_server" --config "$config" --list_episodes \
  --set "replay.checkpoint_path=$run/replay.ckpt,$small" >"$tmp/held" 2>"$tmp/list.err" ||
  { cat "$tmp/list.err" >&2; fail "replay_server --list_episodes failed"; }
# The listing: key actor_id incarnation sequence priority digest; the audit: actor_id
# incarnation sequence digest. An acknowledged episode held with other content does not match.
awk '{print $2, $3, $4, $6}' "$tmp/held" | sort -u >"$tmp/held_ids"
missing=$(comm -23 "$tmp/acknowledged" "$tmp/held_ids" | wc -l)
echo "fault_test: $acknowledged episodes acknowledged, $(wc -l <"$tmp/held") held, $missing missing or changed"
if ((missing > 0)); then
  comm -23 "$tmp/acknowledged" "$tmp/held_ids" | head -5 >&2
  fail "$missing acknowledged episodes are not in the replay with the content the actor sent"
fi

# The final checkpoint evaluates.
"$build_dir/learner/evaluate" --checkpoint "$run/checkpoints" --games 40 --parallel 8 \
  >"$tmp/evaluate.out" 2>&1 || { tail "$tmp/evaluate.out" >&2; fail "evaluate failed"; }
grep -q "40 games, seed 1: mean score" "$tmp/evaluate.out" || fail "evaluate printed no score"
grep "mean score" "$tmp/evaluate.out"
echo "fault_test: passed"
