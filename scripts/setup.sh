#!/usr/bin/env bash
# Installs every system dependency plies needs, from Debian's packages only.
# Idempotent: packages already present are skipped, so a warm machine pays
# nothing. Run as root (or with sudo) on Debian 12.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config
  libtorch-dev libopenblas0-pthread        # LibTorch; OpenBLAS or it falls back to the slow reference BLAS
  libeigen3-dev libhdf5-dev libopencv-dev
  libpng-dev                               # frames read on import (datasets/frames.cpp)
  libxxhash-dev                            # header-only XXH3 (XXH_INLINE_ALL): the native model file's checksum
  libcli11-dev nlohmann-json3-dev libspdlog-dev libfmt-dev
  libsvm-dev libnanoflann-dev
  libopenmpi-dev openmpi-bin
  libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-h5py python3-numpy python3-sklearn python3-torch   # peers for parity tests and benchmarks
  python3-torchvision                      # ResNet-18 parity (tests/models) and the image benchmark
  pybind11-dev python3-dev python3-pytest   # the Python module (python/, `import plies`) and its pytest suite
  ros-core libroscpp-dev libstd-msgs-dev python3-rospy python3-std-msgs   # the ROS 1 node (ros/) and its roscore + rospy test
  clang-22 libclang-rt-22-dev              # RealtimeSanitizer over the engine (scripts/sanitize.sh realtime)
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present"
  exit 0
fi

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "setup: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: done"
