#!/usr/bin/env bash
# Installs the Debian packages hanabi-sad needs (only those missing), then configures and
# builds it (Release by default). Idempotent: with everything installed and built it only
# checks and returns in seconds.
#
#   deploy/setup.sh                  # install what is missing, configure, build
#   BUILD_TYPE=Debug deploy/setup.sh # another CMake build type
#   BUILD_DIR=/path deploy/setup.sh  # another build directory (default: build/)
#   SKIP_BUILD=1 deploy/setup.sh     # install the packages only (deploy/docker/Dockerfile)
#   SKIP_TEST_PACKAGES=1 deploy/setup.sh  # without the packages only tests use (the image)
#   BUILD_TARGETS="learner actor" deploy/setup.sh  # only these targets (default: all of them)
#   WITH_DOCKER=1 deploy/setup.sh    # also the Docker engine and debootstrap (compose_test)
#
# Extra CMake arguments can be passed in CMAKE_ARGS, e.g. a CUDA LibTorch:
#   CMAKE_ARGS="-DCMAKE_PREFIX_PATH=$(python3 -c 'import torch.utils; print(torch.utils.cmake_prefix_path)')"
set -euo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build_dir=${BUILD_DIR:-$repo/build}
build_type=${BUILD_TYPE:-Release}

# Everything comes from Debian 12's archive. libopenblas0-pthread matters: without it Debian's
# LibTorch falls back to the reference BLAS and the paper's LSTM runs about ten times slower.
# libjs-dygraphs is the dashboard's charting library (the learner serves it from
# /usr/share/javascript/dygraphs); gnuplot-nox, jq and fonts-dejavu-core are deploy/plot.sh's;
# openssl is deploy/make_certs.sh's.
packages=(
  g++ make cmake ninja-build ccache pkg-config
  libabsl-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libspdlog-dev
  libtorch-dev libopenblas0-pthread
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev zlib1g-dev
  libcpp-httplib-dev libssl-dev
  libjs-dygraphs gnuplot-nox jq fonts-dejavu-core
  openssl
)
# Only tests use these: docker-compose (v1.29) checks deploy/docker/docker-compose.yml,
# chromium loads the dashboard, chromium-driver and python3-selenium click through the play
# page (tests/play), iproute2 and curl make and query the multi-host test's network
# namespaces, nftables cuts the partition test's links silently (tc's netem and classifiers
# are not in every kernel; nftables' drop rules are), kubernetes-client renders deploy/k8s
# (`kubectl kustomize`; any kubectl already installed does) for python3-yaml to check, and clang with its runtime libraries
# (libFuzzer, the sanitizers) builds deploy/fuzz.sh's targets (llvm: llvm-symbolizer, so that
# a crash's stack names its functions and lines). python3-torch (Debian's PyTorch 1.13) loads
# the .pthw files export_reference writes as the reference's utils.load_weight does
# (tests/reference/torch_load_check.py).
if [[ ${SKIP_TEST_PACKAGES:-0} != 1 ]]; then
  packages+=(docker-compose chromium chromium-driver python3-selenium iproute2 nftables curl python3-yaml clang libclang-rt-dev llvm
    python3-torch)
  command -v kubectl >/dev/null || packages+=(kubernetes-client)
fi
# WITH_DOCKER=1 (tests/deploy/compose_test.sh): the Docker engine (docker.io, 20.10) that builds
# the image and runs the compose file, and debootstrap, which makes its base image where no
# image registry is reachable (deploy/docker/base_image.sh). Not in the default set: docker.io's
# installation starts a daemon where an init system allows it, which a test machine that never
# runs containers should not get.
if [[ ${WITH_DOCKER:-0} == 1 ]]; then
  packages+=(docker.io docker-compose debootstrap)
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing missing Debian packages: ${missing[*]}"
  sudo=()
  if [[ $(id -u) != 0 ]]; then
    command -v sudo >/dev/null || { echo "setup: need root or sudo to install packages" >&2; exit 1; }
    sudo=(sudo)
  fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo[@]}" apt-get update -q
  "${sudo[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# Warn when the BLAS that LibTorch will load is not OpenBLAS.
if command -v update-alternatives >/dev/null; then
  blas=$(update-alternatives --query libblas.so.3-x86_64-linux-gnu 2>/dev/null | sed -n 's/^Value: //p')
  if [[ -n $blas && $blas != *openblas* ]]; then
    echo "setup: warning: libblas.so.3 points at $blas, not OpenBLAS; LibTorch will be slow." >&2
    echo "setup: fix: update-alternatives --set libblas.so.3-x86_64-linux-gnu <openblas path>" >&2
  fi
fi

if [[ ${SKIP_BUILD:-0} == 1 ]]; then exit 0; fi

# Configure a new build directory, or again whenever extra CMake arguments are given.
if [[ ! -f $build_dir/build.ninja || -n ${CMAKE_ARGS:-} ]]; then
  echo "setup: configuring $build_dir ($build_type)"
  # shellcheck disable=SC2086
  cmake -S "$repo" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE="$build_type" ${CMAKE_ARGS:-}
fi
echo "setup: building in $build_dir${BUILD_TARGETS:+ (targets: $BUILD_TARGETS)}"
targets=()
for t in ${BUILD_TARGETS:-}; do targets+=(--target "$t"); done
cmake --build "$build_dir" --parallel "$(nproc)" "${targets[@]}"
