#!/usr/bin/env bash
# deploy/docker/base_image.sh finds the Debian mirror in either format of apt sources, and says
# why when it stops. Before, on a machine whose sources are in /etc/apt/sources.list only (a
# debootstrap system, an upgraded one) the missing sources.list.d/*.sources glob failed under
# pipefail and it exited 1 with no message. Needs neither root nor Docker (--print-mirror).
#
#   tests/deploy/base_image_test.sh [REPO]    # REPO: the checkout (default: this one)
set -euo pipefail
repo=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
script=$repo/deploy/docker/base_image.sh
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failures=0
fail() { echo "FAIL: $*" >&2; failures=$((failures + 1)); }

# expect NAME WANTED: the mirror base_image.sh prints for the apt directory $tmp/NAME.
expect() {
  local got
  if ! got=$(bash "$script" --apt-dir "$tmp/$1" --print-mirror 2>"$tmp/$1.err"); then
    fail "$1: exit $? ($(cat "$tmp/$1.err"))"
    return
  fi
  [[ $got == "$2" ]] || fail "$1: mirror '$got', wanted '$2'"
}

# A debootstrap system: one-line sources.list, no sources.list.d at all.
mkdir -p "$tmp/one_line"
cat >"$tmp/one_line/sources.list" <<'SRC'
# a comment
deb http://mirror.example/debian bookworm main
deb http://mirror.example/debian-security bookworm-security main
SRC
expect one_line http://mirror.example/debian

# One-line with options in brackets, and a bookworm-updates line first.
mkdir -p "$tmp/options/sources.list.d"
cat >"$tmp/options/sources.list.d/mirror.list" <<'SRC'
deb [arch=amd64] https://other.example/debian bookworm-updates main
deb [arch=amd64 signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] https://other.example/debian/ bookworm main
SRC
expect options https://other.example/debian

# A fresh Debian 12: deb822 only (Suites listing several, URIs after them).
mkdir -p "$tmp/deb822/sources.list.d"
cat >"$tmp/deb822/sources.list.d/debian.sources" <<'SRC'
Types: deb
URIs: http://security.example/debian-security
Suites: bookworm-security
Components: main

Types: deb
Suites: bookworm bookworm-updates
URIs: http://deb822.example/debian
Components: main
SRC
expect deb822 http://deb822.example/debian

# Both: the deb822 file wins.
mkdir -p "$tmp/both/sources.list.d"
cp "$tmp/deb822/sources.list.d/debian.sources" "$tmp/both/sources.list.d/"
cp "$tmp/one_line/sources.list" "$tmp/both/"
expect both http://deb822.example/debian

# Nothing at all: the default mirror, as the help says.
mkdir -p "$tmp/none"
expect none http://deb.debian.org/debian

# A stop says why: a bad argument, not being root, a debootstrap that fails (stand-ins for
# docker, which has no such image, and debootstrap, which fails).
if out=$(bash "$script" --bogus 2>&1); then fail "--bogus accepted"; fi
[[ $out == *"unknown argument --bogus"* ]] || fail "--bogus: '$out'"
mkdir -p "$tmp/bin"
printf '#!/bin/sh\nexit 1\n' >"$tmp/bin/docker"
printf '#!/bin/sh\necho "E: no route to the mirror"\nexit 1\n' >"$tmp/bin/debootstrap"
chmod +x "$tmp/bin/docker" "$tmp/bin/debootstrap"
out=$(PATH="$tmp/bin:$PATH" bash "$script" --apt-dir "$tmp/none" 2>&1) && fail "a failing debootstrap passed"
if [[ $(id -u) == 0 ]]; then
  [[ $out == *"no route to the mirror"*"debootstrap failed"* ]] || fail "debootstrap: '$out'"
else
  [[ $out == *"needs root"* ]] || fail "non-root: '$out'"
fi

if ((failures)); then
  echo "base_image_test: $failures failure(s)" >&2
  exit 1
fi
echo "base_image_test: mirrors found in every apt sources format; stops say why"
