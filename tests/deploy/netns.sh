# Shared by the tests that run the system across "hosts" made of network namespaces (source
# it; not a command): multi_host_test.sh and partition_test.sh. Sets $tag (this test's prefix
# for its namespaces and links), $tmp (a scratch directory) and $pids (the services started
# with in_ns_bg); on exit it stops every service (SIGTERM to its process group, SIGKILL after
# 20 s), deletes every namespace the test made (and with them every link), undoes the /run/netns
# mount `ip netns add` may have made, shows the logs' tails on failure and removes $tmp (kept on
# a failure when KEEP_TMP is set).
#
# Everything enters a namespace with `nsenter --net`: `ip netns exec` and `ip -n` also remount
# / and /sys, which fails in a chroot (as in ../shared/tools/fresh-machine-check).

# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"

# Skipped (77) where the machine cannot run it; under CI=true a failure instead, so that CI
# never passes without having run it.
skip() {
  if [[ ${CI:-} == true ]]; then echo "FAIL (CI=true, so not skipped): $*" >&2; exit 1; fi
  echo "SKIP: $*"
  exit 77
}
fail() { echo "FAIL: $*" >&2; exit 1; }

((EUID == 0)) || skip "needs root to make network namespaces"
command -v ip >/dev/null || skip "needs iproute2 (ip)"
command -v nsenter >/dev/null || skip "needs nsenter (util-linux)"
command -v curl >/dev/null || skip "needs curl"
command -v jq >/dev/null || skip "needs jq"

tag=hs$$
tmp=$(mktemp -d)
pids=()
namespaces=()
# `ip netns add` makes /run/netns a mount point when it is not one; the test undoes that.
run_netns_was_mounted=0
mountpoint -q /run/netns 2>/dev/null && run_netns_was_mounted=1
# True once no process group of $pids is left.
netns_groups_gone() {
  local pid
  for pid in "${pids[@]}"; do kill -0 -- "-$pid" 2>/dev/null && return 1; done
  return 0
}
netns_cleanup() {
  local rc=$?
  # Each service runs in a process group of its own (in_ns_bg): SIGTERM to the whole group,
  # then SIGKILL to what is left after 20 s. (Signalling only the background job's pid left
  # the services running once their namespaces were gone.)
  local pid ns
  for pid in "${pids[@]}"; do kill -TERM -- "-$pid" 2>/dev/null || true; done
  poll_until 20 0.2 netns_groups_gone || true
  for pid in "${pids[@]}"; do
    kill -KILL -- "-$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
  for ns in "${namespaces[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  if ((!run_netns_was_mounted)) && [[ -z $(ip netns list 2>/dev/null) ]]; then
    umount /run/netns 2>/dev/null || true
  fi
  if ((rc != 0)); then
    for log in "$tmp"/*.log; do
      [[ -f $log ]] && { echo "--- $(basename "$log") (last lines)"; tail -n 15 "$log"; }
    done
  fi
  if ((rc != 0)) && [[ -n ${KEEP_TMP:-} ]]; then
    echo "the test's files are kept in $tmp (KEEP_TMP)"
  else
    rm -rf "$tmp"
  fi
  exit "$rc"
}
trap netns_cleanup EXIT
trap 'exit 1' INT TERM

# netns_add NAME: a namespace of this test, its loopback up.
netns_add() {
  ip netns add "$1" || return
  namespaces+=("$1")
  nsenter --net="/run/netns/$1" ip link set lo up
}
# netns_run NAMESPACE COMMAND...: runs it in that network namespace (only that one).
netns_run() { local ns=$1; shift; nsenter --net="/run/netns/$ns" "$@"; }
# in_ns HOST COMMAND... and in_ns_bg HOST COMMAND...: in the namespace $tag-HOST; _bg in the
# background, in a new session and process group whose id is $! (a background job of a script
# is no group leader, so setsid does not fork), appended to $pids.
in_ns() { local h=$1; shift; netns_run "$tag-$h" "$@"; }
in_ns_bg() {
  local h=$1; shift
  setsid nsenter --net="/run/netns/$tag-$h" "$@" &
  pids+=($!)
}
