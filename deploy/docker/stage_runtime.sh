#!/usr/bin/env bash
# The runtime stage's files, for deploy/docker/Dockerfile (run in its build stage, after the
# build): copies the service binaries (replay_server, learner, actor, evaluate, health_probe)
# under their build/ paths, the deploy scripts that start them and the run configs into
# OUT/opt/hanabi-sad, and writes OUT/runtime-packages: the Debian packages that hold the shared
# libraries those binaries load (ldd, then dpkg -S), plus libjs-dygraphs, whose files the
# learner's dashboard serves. The runtime stage installs exactly those, so the list never goes
# stale when a library changes.
#
#   deploy/docker/stage_runtime.sh OUT [BUILD_DIR]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
out=${1:?usage: stage_runtime.sh OUT [BUILD_DIR]}
build_dir=${2:-$repo/build}

binaries=(replay_server/replay_server learner/learner learner/evaluate actor/actor
          common/rpc/health_probe)
dest=$out/opt/hanabi-sad
mkdir -p "$dest/build" "$dest/deploy"
for b in "${binaries[@]}"; do
  [[ -x $build_dir/$b ]] || { echo "stage_runtime: no $build_dir/$b" >&2; exit 1; }
  install -D -m 0755 "$build_dir/$b" "$dest/build/$b"
done
# run_*.sh start the services (SKIP_SETUP=1 in the image); lib.sh is what they source.
cp "$repo"/deploy/run_replay_server.sh "$repo"/deploy/run_learner.sh "$repo"/deploy/run_actor.sh \
   "$repo"/deploy/lib.sh "$dest/deploy/"
cp -r "$repo/deploy/configs" "$dest/deploy/configs"

# Each shared library resolved to its real file, then to the package that installed it
# (merged /usr: dpkg may know the file under /lib or /usr/lib).
declare -A packages=([libjs-dygraphs]=1)
while read -r lib; do
  real=$(readlink -f "$lib")
  pkg=
  for candidate in "$real" "${real/#\/usr\/lib\//\/lib\/}" "${real/#\/lib\//\/usr\/lib\/}" \
                   "$lib" "${lib/#\/usr\/lib\//\/lib\/}" "${lib/#\/lib\//\/usr\/lib\/}"; do
    pkg=$(dpkg -S "$candidate" 2>/dev/null | head -1 | cut -d: -f1) && [[ -n $pkg ]] && break
  done
  [[ -n $pkg ]] || { echo "stage_runtime: no package holds $lib ($real)" >&2; exit 1; }
  packages[$pkg]=1
done < <(for b in "${binaries[@]}"; do ldd "$build_dir/$b"; done |
         awk '$2 == "=>" && $3 ~ /^\// {print $3} $1 ~ /^\// {print $1}' | sort -u)
printf '%s\n' "${!packages[@]}" | sort >"$out/runtime-packages"
echo "stage_runtime: ${#binaries[@]} binaries; runtime packages: $(tr '\n' ' ' <"$out/runtime-packages")"
