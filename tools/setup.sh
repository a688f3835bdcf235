#!/usr/bin/env bash
# Installs, from Debian's archive, every package MeshPipe needs to build, test and run.
# Idempotent: only missing packages are installed; a second run installs nothing.
# Usage: tools/setup.sh            (as root, or with sudo available)
set -euo pipefail

# One package per line: what it is for.
PACKAGES=(
  g++                 # C++17 compiler
  cmake               # build system
  ninja-build         # fast parallel builds
  make                # the top-level Makefile
  pkg-config          # finds LZ4
  libeigen3-dev       # Vec2/Vec3/Vec4 and linear algebra (core)
  libtbb-dev          # parallel loops and sorts (core, ooc, ops)
  libembree-dev       # closest-point queries of `meshpipe compare` (ops)
  libmeshoptimizer-dev  # the simplification benchmark compares against meshoptimizer (bench)
  libcgal-dev         # ... and against CGAL's edge collapse (bench/bench_peers)
  liblz4-dev          # compression of store pages (ooc)
  libxxhash-dev       # checksums of store pages (ooc)
  nlohmann-json3-dev  # the store manifest (ooc)
  pybind11-dev        # the meshpipe Python module
  python3-dev         # Python headers for the module
  python3-numpy       # numpy arrays in the Python API
  python3-pytest      # Python tests
  python3-pytest-timeout  # a hanging Python test fails instead of blocking the run
  python3-tqdm        # progress bars in the Python API
  libgtest-dev        # C++ tests
  libbenchmark-dev    # C++ benchmarks
  dpkg-dev            # unpacks Debian's oneTBB source for `make tsan` (tools/tsan_tbb.sh)
  clang-14            # builds the fuzz harnesses (make fuzz)
  libfuzzer-14-dev    # libFuzzer, the engine of the fuzz harnesses
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present, nothing to install"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
