#!/usr/bin/env bash
# One setup for users, developers and CI on Debian 12: installs the Debian packages volcast
# needs (only those missing), configures with a CMake preset and builds with Ninja.
# Idempotent: a second run installs nothing and rebuilds only what changed.
#   tools/setup.sh [PRESET]     PRESET: release (default), debug, asan, mpi, ci
set -euo pipefail
preset="${1:-release}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

packages=(
  build-essential cmake ninja-build pkg-config git
  libopenvdb-dev libopenvdb-tools libboost-iostreams-dev libtbb-dev libblosc-dev zlib1g-dev
  nlohmann-json3-dev libxxhash-dev
  libvulkan-dev vulkan-validationlayers mesa-vulkan-drivers vulkan-tools
  glslang-tools glslang-dev clang-format
  libopenimageio-dev openimageio-tools
  libgtest-dev libgmock-dev
  libgdcm-dev libgdcm-tools libnifti2-dev dcm2niix libtiff-dev libhdf5-dev
  gnuplot-nox
  libglfw3-dev libimgui-dev xvfb xauth
  pybind11-dev python3-dev python3-numpy python3-pytest
  time
)
# The presets that build volcast convert for MPI jobs (CMakePresets.json: VOLCAST_MPI).
case "$preset" in ci|mpi) packages+=(libopenmpi-dev openmpi-bin) ;; esac

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends \
    "${missing[@]}" >/dev/null
fi

cd "$root"
cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset"
