# shellcheck shell=bash
# The one wait of the tests in tests/deploy (source it; not a command), as tests/poll_until.h
# is the C++ tests' one: a condition polled until it holds or a deadline passes.
#
# poll_until TIMEOUT_S INTERVAL_S COMMAND [ARG...]: runs COMMAND at once, then every INTERVAL_S
# seconds, until it succeeds (then returns 0) or TIMEOUT_S seconds have passed since the call
# (then returns 1, after one last run at the deadline). Both may be fractional (0.5); COMMAND's
# own run time counts against the timeout. COMMAND runs in this shell, so a function that sets
# the caller's variables or calls `fail` (exit) behaves as it would inline; a compound
# condition is a small function of the test's. Returns 2 on a bad argument.
#
# Needs bash 5 (EPOCHREALTIME). Its locals are prefixed: COMMAND sees them (bash scopes
# dynamically), and must not set one by accident.
poll_until() {
  if [[ -z ${EPOCHREALTIME:-} ]]; then
    echo "poll_until: needs bash 5 (EPOCHREALTIME)" >&2
    return 2
  fi
  local __poll_s __poll_whole __poll_frac __poll_now __poll_left __poll_pause __poll_deadline
  local -a __poll_us=()
  for __poll_s in "${1:-}" "${2:-}"; do  # seconds -> microseconds
    __poll_whole=${__poll_s%%.*} __poll_frac=
    [[ $__poll_s == *.* ]] && __poll_frac=${__poll_s#*.}
    if [[ ! $__poll_whole$__poll_frac =~ ^[0-9]+$ ]]; then
      echo "poll_until: not a number of seconds: '$__poll_s' (poll_until TIMEOUT_S INTERVAL_S COMMAND...)" >&2
      return 2
    fi
    __poll_frac=${__poll_frac}000000
    __poll_us+=($((10#${__poll_whole:-0} * 1000000 + 10#${__poll_frac:0:6})))
  done
  shift 2
  (($#)) || { echo "poll_until: no command (poll_until TIMEOUT_S INTERVAL_S COMMAND...)" >&2; return 2; }
  # EPOCHREALTIME without its decimal separator (locale's): microseconds.
  __poll_deadline=$((${EPOCHREALTIME//[!0-9]/} + __poll_us[0]))
  while true; do
    "$@" && return 0
    __poll_now=${EPOCHREALTIME//[!0-9]/}
    __poll_left=$((__poll_deadline - __poll_now))
    ((__poll_left > 0)) || return 1
    ((__poll_left < __poll_us[1])) || __poll_left=${__poll_us[1]}
    printf -v __poll_pause '%d.%06d' $((__poll_left / 1000000)) $((__poll_left % 1000000))
    sleep "$__poll_pause"
  done
}
