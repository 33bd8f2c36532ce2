#!/usr/bin/env bash
# Makes a secrets directory for a run across machines: a CA, one server certificate for the
# replay server and the learner, and three bearer tokens. Every service and client takes it as
# --secrets DIR (the run scripts pass --secrets through; compose and Kubernetes mount it).
#
#   deploy/make_certs.sh DIR [--host NAME_OR_IP]... [--days N] [--in_build_context]
#
#   DIR                  created if missing; refuses to overwrite an existing ca.pem, and
#                        refuses a DIR inside this repository, the build context of
#                        deploy/docker/Dockerfile, unless --in_build_context is given
#   --host NAME_OR_IP    a name or address clients reach the servers by (repeatable); always
#                        included: localhost, 127.0.0.1, ::1 and the compose and Kubernetes
#                        service names (replay, learner, hanabi-replay, hanabi-learner)
#   --days N             validity of the certificates (default 365)
#   --in_build_context   allow a DIR inside the repository, when .dockerignore leaves it out
#                        of every image (checked): deploy/k8s/base/secrets, which kustomize
#                        needs beside its kustomization; prefer a directory outside otherwise
#   -h, --help           print this and exit
#
# DIR then holds:
#   ca.pem                    the CA's certificate (every client verifies the servers by it)
#   ca/ca.key                 the CA's key, apart in a directory of its own (mode 0700, the key
#                             0600) so that nothing that mounts or copies the files of DIR, nor
#                             a `chmod g+r DIR/*`, carries or exposes it; keep it off the run's
#                             machines (it signs server certificates, no service reads it)
#   server.pem, server.key    for the replay server and the learner
#   actor.token               for actors (insert episodes, lease slots, read weights)
#   learner.token             for the learner (the only one who may sample and set priorities)
#   viewer.token              for people and scrapers (status, metrics, the dashboard)
# An actor's machine needs only ca.pem and actor.token. Keys and tokens are mode 0600.
set -euo pipefail

usage() { sed -n '2,/^[^#]/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}"; }
die() { echo "make_certs: $*" >&2; exit 2; }
for arg in "$@"; do
  if [[ $arg == -h || $arg == --help ]]; then usage; exit 0; fi
done

dir=
days=365
in_context=0
hosts=(localhost 127.0.0.1 ::1 replay learner hanabi-replay hanabi-learner)
while (($#)); do
  case $1 in
    --host) (($# >= 2)) && [[ -n $2 ]] || die "--host needs a name or address"
      hosts+=("$2"); shift 2 ;;
    --host=?*) hosts+=("${1#*=}"); shift ;;
    --days) (($# >= 2)) || die "--days needs a number"; days=$2; shift 2 ;;
    --days=*) days=${1#*=}; shift ;;
    --in_build_context) in_context=1; shift ;;
    -*) die "unknown option $1 (see --help)" ;;
    *) [[ -z $dir ]] || die "one DIR only (got $dir and $1)"; dir=$1; shift ;;
  esac
done
[[ -n $dir ]] || { usage >&2; die "DIR is required"; }
[[ $days =~ ^[1-9][0-9]*$ ]] || die "--days must be a positive number, not '$days'"
command -v openssl >/dev/null || die "openssl is missing (apt-get install openssl)"
[[ ! -e $dir/ca.pem ]] || die "$dir/ca.pem exists; use a new directory"

# Keys and tokens inside the build context would be copied into any image built from it
# (the Dockerfile's COPY . .), unless .dockerignore leaves them out.
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
target=$(realpath -m "$dir")
if [[ $target == "$repo" || $target == "$repo"/* ]]; then
  if ((!in_context)); then
    die "$dir is inside $repo, the build context of deploy/docker/Dockerfile, so an image" \
      "built from it could carry the keys: write the secrets outside (e.g. ~/hanabi-secrets)," \
      "or give --in_build_context for a directory that .dockerignore leaves out" \
      "(deploy/k8s/base/secrets, deploy/docker/secrets)"
  fi
  command -v python3 >/dev/null || die "--in_build_context needs python3 to check .dockerignore"
  python3 "$repo/deploy/docker/build_context.py" --excludes "$target" "$repo" ||
    die "$dir is inside the build context and .dockerignore does not leave it out; add it" \
      "there first, or write the secrets outside $repo"
fi
mkdir -p "$dir"
umask 077

# Subject alternative names: IP: for addresses, DNS: for names.
san=
for h in "${hosts[@]}"; do
  if [[ $h =~ ^[0-9.]+$ || $h == *:* ]]; then san+="IP:$h,"; else san+="DNS:$h,"; fi
done
san=${san%,}

mkdir -m 700 "$dir/ca"
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days "$days" \
  -subj "/CN=hanabi-sad run CA" -keyout "$dir/ca/ca.key" -out "$dir/ca.pem" 2>/dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
  -subj "/CN=hanabi-sad server" -keyout "$dir/server.key" -out "$dir/server.csr" 2>/dev/null
openssl x509 -req -in "$dir/server.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca/ca.key" \
  -CAcreateserial -days "$days" -out "$dir/server.pem" \
  -extfile <(printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth\n' "$san") 2>/dev/null
rm -f "$dir/server.csr" "$dir/ca.srl"
for role in actor learner viewer; do
  openssl rand -base64 32 | tr -d '=\n' | tr '+/' '-_' >"$dir/$role.token"
done
chmod 644 "$dir/ca.pem" "$dir/server.pem"
echo "make_certs: wrote $dir (server names: ${hosts[*]})"
