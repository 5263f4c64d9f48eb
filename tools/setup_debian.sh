#!/usr/bin/env bash
# Installs every Debian 12 package bevel's build, tests and tools need. Idempotent; run as root.
# Nothing else is ever downloaded: Bazel resolves all dependencies to these system packages.
set -euo pipefail

PACKAGES=(
  bazel-bootstrap bazel-platforms bazel-rules-java bazel-skylib
  build-essential pkg-config clang-format
  libeigen3-dev libabsl-dev libprotobuf-dev protobuf-compiler
  libceres-dev libgoogle-glog-dev libgflags-dev
  libtorch-dev libgloo-dev libgtest-dev libgmock-dev libbenchmark-dev
  libsimdjson-dev nlohmann-json3-dev libpng-dev libcairo2-dev fonts-dejavu-core libnanoflann-dev
  clang-14 libclang-rt-14-dev llvm-14
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  echo "setup: missing packages: ${missing[*]}; run this script as root" >&2
  exit 1
fi

echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "setup: done"
