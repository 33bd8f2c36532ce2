#!/usr/bin/env bash
# Secrets never enter an image. In a copy of the repository's files, the secrets are made
# wherever the docs tell a user to make them (every `deploy/make_certs.sh DIR` of the README,
# docs/, the compose file and the kustomization that names a DIR inside the repository), plus
# stray keys and tokens at several depths; then the build context that `docker build` would
# send (deploy/docker/build_context.py, .dockerignore's rules) must hold no key, no token and
# nothing under a secrets directory, and must still hold the sources. Also: make_certs.sh
# refuses a directory inside the repository without --in_build_context, and one that
# .dockerignore does not leave out even with it, writing nothing.
#
#   tests/deploy/docker_context_test.sh [REPO]
set -euo pipefail
repo=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
command -v python3 >/dev/null || { echo "FAIL: no python3" >&2; exit 1; }
command -v openssl >/dev/null || { echo "FAIL: no openssl (deploy/setup.sh installs it)" >&2; exit 1; }
tmp=$(mktemp -d)
probe=$repo/.docker_context_test_$$
trap 'rm -rf "$tmp" "$probe" "$repo/deploy/.docker_context_test_$$"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

# The repository's files (empty stand-ins but for .dockerignore and the scripts that run).
ctx=$tmp/ctx
mkdir -p "$ctx"
(cd "$repo" && find . -path ./.git -prune -o -path './build*' -prune -o -path ./runs -prune \
   -o -type f -print) | while read -r f; do
  mkdir -p "$ctx/$(dirname "$f")"
  : >"$ctx/$f"
done
cp "$repo/.dockerignore" "$ctx/.dockerignore"
mkdir -p "$ctx/deploy/docker"
cp -p "$repo/deploy/make_certs.sh" "$ctx/deploy/make_certs.sh"
cp -p "$repo/deploy/docker/build_context.py" "$ctx/deploy/docker/build_context.py"

# Every secrets directory the docs name inside the repository.
mapfile -t named < <(grep -rhoE 'make_certs\.sh +[^ `]+' "$repo/README.md" "$repo/deploy" \
  $( [[ -d $repo/docs ]] && echo "$repo/docs" ) 2>/dev/null |
  awk '{print $2}' | grep / | grep -vE '^(-|[$]|~|/)' | sort -u)
named+=(deploy/docker/secrets deploy/k8s/base/secrets)
mapfile -t named < <(printf '%s\n' "${named[@]}" | sort -u)
"$repo/deploy/make_certs.sh" "$tmp/made" >/dev/null
# The CA's key is kept apart from the files that travel (ca/, 0700; the key 0600), so that a
# `chmod g+r DIR/*.*` or a mount of DIR's files never carries it.
[[ -f $tmp/made/ca/ca.key && ! -e $tmp/made/ca.key ]] || fail "make_certs.sh: ca.key not in ca/"
[[ $(stat -c %a "$tmp/made/ca") == 700 && $(stat -c %a "$tmp/made/ca/ca.key") == 600 ]] ||
  fail "make_certs.sh: ca/ is $(stat -c %a "$tmp/made/ca"), ca/ca.key $(stat -c %a "$tmp/made/ca/ca.key")"
for dir in "${named[@]}"; do
  mkdir -p "$ctx/$dir"
  cp -pr "$tmp/made/"* "$ctx/$dir/"
done
# Stray ones: a key and a token at the top, deep down, and a secrets directory elsewhere.
: >"$ctx/server.key"; : >"$ctx/viewer.token"
mkdir -p "$ctx/deploy/configs/old" "$ctx/tests/secrets"
: >"$ctx/deploy/configs/old/ca.key"; : >"$ctx/deploy/configs/old/actor.token"
: >"$ctx/tests/secrets/notes.txt"

python3 "$ctx/deploy/docker/build_context.py" "$ctx" >"$tmp/context"
leaked=$(grep -E '(\.key|\.token)$|(^|/)secrets/' "$tmp/context" || true)
[[ -z $leaked ]] || fail "the build context would carry: $(echo "$leaked" | head -5 | tr '\n' ' ')"
for must in CMakeLists.txt deploy/setup.sh deploy/docker/Dockerfile common/CMakeLists.txt \
    deploy/configs/sad_2p.textproto; do
  grep -qx "$must" "$tmp/context" || fail "the build context lacks $must"
done
echo "docker context: $(wc -l <"$tmp/context") files, no key or token (secrets made in:" \
  "${named[*]})"

# The guard: inside the repository only with the flag, and only where .dockerignore excludes.
rc=0
out=$("$repo/deploy/make_certs.sh" "$probe" 2>&1) || rc=$?
((rc == 2)) && [[ $out == *--in_build_context* ]] ||
  fail "make_certs.sh wrote inside the repository without --in_build_context (rc $rc): $out"
[[ ! -e $probe ]] || fail "make_certs.sh left $probe behind after refusing"
rc=0
out=$("$repo/deploy/make_certs.sh" "$repo/deploy/.docker_context_test_$$" --in_build_context 2>&1) ||
  rc=$?
((rc == 2)) && [[ $out == *".dockerignore does not leave it out"* ]] ||
  fail "make_certs.sh wrote where .dockerignore admits files (rc $rc): $out"
[[ ! -e $repo/deploy/.docker_context_test_$$ ]] || fail "make_certs.sh left a directory behind"
"$repo/deploy/make_certs.sh" "$tmp/outside" >/dev/null || fail "make_certs.sh refused a directory outside"
echo "docker_context_test: passed"
