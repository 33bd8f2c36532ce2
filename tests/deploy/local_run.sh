# Shared by the tests that drive deploy/local.sh (source it; not a command): a scratch
# directory $tmp with the run in $tmp/run, local.sh stopped with SIGTERM and the scratch
# removed on exit, `fail` showing the logs' tails, `http_get`, the learner's status and update
# count, and `service_pid`.
tmp=$(mktemp -d)
run=$tmp/run
local_pid=  # set it to local.sh's pid once started
cleanup() {
  if [[ -n $local_pid ]] && kill -0 "$local_pid" 2>/dev/null; then
    kill -TERM "$local_pid" 2>/dev/null || true
    wait "$local_pid" 2>/dev/null || true
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT
fail() {
  echo "FAIL: $*" >&2
  for log in "$run"/logs/*.log "$tmp/local.out"; do
    [[ -f $log ]] && { echo "--- $log (tail)" >&2; tail -8 "$log" >&2; }
  done
  exit 1
}

# GET PATH from the learner's HTTP port with bash's /dev/tcp (no curl on a minimal machine):
# prints the body.
http_get() {
  local port=$1 path=$2 response
  exec 3<>"/dev/tcp/127.0.0.1/$port" || return 1
  printf 'GET %s HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n' "$path" >&3
  response=$(cat <&3)
  exec 3<&-
  printf '%s' "${response#*$'\r\n\r\n'}"
}

# The learner's /status JSON, or nothing while it is not serving.
learner_status() {
  local port
  port=$(cat "$run/http.port" 2>/dev/null) || return 0
  http_get "$port" /status 2>/dev/null || true
}
# The learner's update count, or nothing.
updates() { learner_status | jq -r '.updates // empty' 2>/dev/null || true; }
# The pid of the (first) process whose command line matches $1.
service_pid() { pgrep -f -- "$1" | head -1; }
