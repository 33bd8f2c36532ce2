#!/usr/bin/env bash
# Makes the base image the Dockerfile starts from, debian:12-slim, when Docker has none: for a
# machine that reaches a Debian mirror but no image registry. A minimal Debian 12 root file
# system (debootstrap --variant=minbase bookworm) from the mirror this machine's apt uses,
# imported with `docker import`. Needs root (debootstrap) and the debootstrap package.
#
#   deploy/docker/base_image.sh [--mirror URL] [--tag NAME]
#
#   --mirror URL   the Debian mirror (default: the first http(s) URI of this machine's apt
#                  sources for bookworm, else http://deb.debian.org/debian)
#   --tag NAME     the image to make (default: debian:12-slim)
#
# With an image of that name already present it does nothing. The image's apt sources are
# bookworm, bookworm-updates and bookworm-security from the same mirror, as on a Debian
# machine, so the packages in the image are the versions this machine installs.
set -euo pipefail

usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "base_image: $*" >&2; exit 2; }
tag=debian:12-slim
mirror=
while (($#)); do
  case $1 in
    -h|--help) usage; exit 0 ;;
    --mirror) (($# >= 2)) || die "--mirror needs a value"; mirror=$2; shift 2 ;;
    --tag) (($# >= 2)) || die "--tag needs a value"; tag=$2; shift 2 ;;
    *) die "unknown argument $1 (see --help)" ;;
  esac
done

if docker image inspect "$tag" >/dev/null 2>&1; then
  echo "base_image: $tag is present"
  exit 0
fi
command -v debootstrap >/dev/null || die "debootstrap is not installed (apt-get install debootstrap)"
[[ $(id -u) == 0 ]] || die "debootstrap needs root"

if [[ -z $mirror ]]; then
  # deb822 (.sources) first, then one-line .list files; the first bookworm http(s) URI wins.
  mirror=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null |
           awk '/^URIs:/ {u=$2} /^Suites:/ && / bookworm( |$)/ && u ~ /^https?:/ {print u; exit}')
  if [[ -z $mirror ]]; then
    mirror=$(cat /etc/apt/sources.list 2>/dev/null |
             awk '$1 == "deb" && $3 == "bookworm" && $2 ~ /^https?:/ {print $2; exit}')
  fi
  mirror=${mirror:-http://deb.debian.org/debian}
fi
security=${mirror%/debian}/debian-security

root=$(mktemp -d /var/tmp/base_image.XXXXXX)
trap 'rm -rf "$root"' EXIT
echo "base_image: debootstrap --variant=minbase bookworm from $mirror (a few minutes)"
debootstrap --variant=minbase bookworm "$root" "$mirror" >"$root.log" 2>&1 ||
  { tail -20 "$root.log" >&2; rm -f "$root.log"; die "debootstrap failed"; }
rm -f "$root.log"
cat >"$root/etc/apt/sources.list" <<EOF
deb $mirror bookworm main
deb $mirror bookworm-updates main
deb $security bookworm-security main
EOF
# What the official slim image leaves out: apt's package lists and caches, documentation.
rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/usr/share/doc/* \
       "$root"/usr/share/man/* "$root"/usr/share/info/*
tar -C "$root" --numeric-owner -c . |
  docker import --change 'CMD ["bash"]' --change 'ENV LANG=C.UTF-8' - "$tag" >/dev/null
echo "base_image: made $tag ($(docker image inspect -f '{{.Size}}' "$tag" | numfmt --to=iec))"
