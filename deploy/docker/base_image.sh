#!/usr/bin/env bash
# Makes the base image the Dockerfile starts from, debian:12-slim, when Docker has none: for a
# machine that reaches a Debian mirror but no image registry. A minimal Debian 12 root file
# system (debootstrap --variant=minbase bookworm) from the mirror this machine's apt uses,
# imported with `docker import`. Needs root (debootstrap) and the debootstrap package.
#
#   deploy/docker/base_image.sh [--mirror URL] [--tag NAME] [--print-mirror]
#
#   --mirror URL     the Debian mirror (default: the first http(s) URI for bookworm in this
#                    machine's apt sources, in either format: deb822 `*.sources` files and
#                    one-line `sources.list` / `*.list` files; else http://deb.debian.org/debian)
#   --tag NAME       the image to make (default: debian:12-slim)
#   --print-mirror   print the mirror it would use and stop (needs neither root nor Docker)
#   --apt-dir DIR    read the apt sources under DIR instead of /etc/apt
#
# With an image of that name already present it does nothing. The image's apt sources are
# bookworm, bookworm-updates and bookworm-security from the same mirror, as on a Debian
# machine, so the packages in the image are the versions this machine installs.
set -euo pipefail

usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "base_image: $*" >&2; exit 2; }
# Whatever stops it says where and what.
trap 'echo "base_image: stopped: \"$BASH_COMMAND\" failed (line $LINENO)" >&2' ERR
tag=debian:12-slim
mirror=
print_mirror=false
apt_dir=/etc/apt
while (($#)); do
  case $1 in
    -h|--help) usage; exit 0 ;;
    --mirror) (($# >= 2)) || die "--mirror needs a value"; mirror=$2; shift 2 ;;
    --tag) (($# >= 2)) || die "--tag needs a value"; tag=$2; shift 2 ;;
    --print-mirror) print_mirror=true; shift ;;
    --apt-dir) (($# >= 2)) || die "--apt-dir needs a value"; apt_dir=$2; shift 2 ;;
    *) die "unknown argument $1 (see --help)" ;;
  esac
done

# The first bookworm http(s) URI of the apt sources: deb822 files first, then one-line ones
# (whose options in brackets, `deb [signed-by=...] URI SUITE ...`, are skipped). Files that are
# absent are no error: a debootstrap system has sources.list only, a fresh Debian 12 only
# sources.list.d/debian.sources.
apt_mirror() {
  local f
  shopt -s nullglob
  for f in "$apt_dir"/sources.list.d/*.sources; do
    awk '/^[[:space:]]*$/ {u = ""; s = ""}
         /^URIs:/ {u = $2} /^Suites:/ {s = $0}
         u ~ /^https?:/ && s ~ /[[:space:]]bookworm([[:space:]]|$)/ {print u; exit}' "$f"
  done
  for f in "$apt_dir"/sources.list "$apt_dir"/sources.list.d/*.list; do
    [[ -r $f ]] || continue
    awk '$1 == "deb" {
           i = 2
           if ($i ~ /^\[/) { while (i <= NF && $i !~ /\]$/) i++; i++ }
           if ($i ~ /^https?:/ && $(i + 1) == "bookworm") {print $i; exit}
         }' "$f"
  done
  shopt -u nullglob
}

if [[ -z $mirror ]]; then
  mirror=$(apt_mirror)
  mirror=${mirror%%$'\n'*}
  mirror=${mirror:-http://deb.debian.org/debian}
fi
mirror=${mirror%/}
if $print_mirror; then
  echo "$mirror"
  exit 0
fi

if docker image inspect "$tag" >/dev/null 2>&1; then
  echo "base_image: $tag is present"
  exit 0
fi
command -v debootstrap >/dev/null || die "debootstrap is not installed (apt-get install debootstrap)"
[[ $(id -u) == 0 ]] || die "debootstrap needs root"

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
