#!/usr/bin/env bash
# Installs every dependency (Debian 12 packages) and builds Release into build/.
# Idempotent: when all packages are present and the build is current, it only
# runs an incremental build. Usage: bash scripts/setup.sh [--deps-only]
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libceres-dev
  libopencv-dev libtiff-dev
  libembree-dev
  libopen3d-dev
  libassimp-dev libtinygltf-dev libstb-dev
  libtorch-dev libopenblas0-pthread libgloo-dev
  libcli11-dev nlohmann-json3-dev libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev chromium
  python3-numpy python3-tifffile
  python3-dev pybind11-dev python3-pytest python3-matplotlib python3-opencv
  slurm-wlm munge
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" ||
    missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
[ "${1:-}" = "--deps-only" ] && exit 0

# Build (incremental; ccache keeps rebuilds cheap, also across clones: paths
# below the source tree are hashed relative to it). The log is shown only on
# failure, so an up-to-date tree prints nothing.
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD} CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-1}
BUILD_DIR=${BUILD_DIR:-build}
jobs=$(nproc)
mkdir -p "$BUILD_DIR"
if [ ! -f "$BUILD_DIR/build.ninja" ]; then
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    ${CMAKE_ARGS:-} >"$BUILD_DIR/configure.log" 2>&1 ||
    { cat "$BUILD_DIR/configure.log" >&2; exit 1; }
fi
# BUILD_TARGETS (space-separated) builds only those targets.
# shellcheck disable=SC2086
if ! cmake --build "$BUILD_DIR" -j "$jobs" ${BUILD_TARGETS:+--target $BUILD_TARGETS} \
  >"$BUILD_DIR/build.log" 2>&1; then
  grep -E "error|Error|FAILED" -A3 "$BUILD_DIR/build.log" | head -60 >&2
  echo "setup: build failed (full log: $BUILD_DIR/build.log)" >&2
  exit 1
fi
