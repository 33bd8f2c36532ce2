# Shell functions for the tests that start containers (source it; not a command).
#
# ensure_dockerd: uses the Docker daemon that answers, or starts Debian's dockerd (docker.io)
# when none runs. The daemon it starts gets its bridge and its networks' address pools inside
# the benchmarking range 198.18.0.0/15 (198.19.0.0/16; the multi-host namespaces use
# 198.18.0.0/24), never 10/8, 172.16/12 or 192.168/16, which the machine's own networks may
# use; its config and log are under /run/hanabi-dockerd. It is left running for the next test
# (images stay in /var/lib/docker): starting it takes seconds, building the image minutes.
# Sets DOCKER (the client: Debian's /usr/bin/docker, which matches the daemon, when present).

# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"

DOCKER=$(command -v /usr/bin/docker || command -v docker || true)

ensure_dockerd() {
  [[ -n $DOCKER ]] || { echo "dockerd.sh: no docker client (apt-get install docker.io)" >&2; return 1; }
  "$DOCKER" info >/dev/null 2>&1 && return 0
  command -v dockerd >/dev/null || { echo "dockerd.sh: no dockerd (apt-get install docker.io)" >&2; return 1; }
  [[ $(id -u) == 0 ]] || { echo "dockerd.sh: starting dockerd needs root" >&2; return 1; }
  local state=/run/hanabi-dockerd
  mkdir -p "$state"
  cat >"$state/daemon.json" <<'EOF'
{
  "bip": "198.19.0.1/24",
  "default-address-pools": [{"base": "198.19.128.0/17", "size": 24}],
  "log-driver": "json-file",
  "log-opts": {"max-size": "20m"}
}
EOF
  echo "dockerd.sh: starting dockerd (config $state/daemon.json, log $state/dockerd.log)"
  # containerd is started by dockerd itself when its socket is absent.
  setsid dockerd --config-file "$state/daemon.json" --pidfile "$state/dockerd.pid" \
    >"$state/dockerd.log" 2>&1 </dev/null &
  poll_until 60 0.5 "$DOCKER" info >/dev/null 2>&1 && return 0
  echo "dockerd.sh: dockerd did not answer within 60 s; its log ends:" >&2
  tail -20 "$state/dockerd.log" >&2
  return 1
}
