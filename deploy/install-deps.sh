#!/usr/bin/env bash
# Installs every build and run-time dependency of rendernode from Debian 12 packages, then the
# Python client's from PyPI into ./.venv (deploy/install-python.sh) and, where Go is present,
# grpcurl and grpc-health-probe into ./.tools/bin (deploy/install-go-tools.sh).
# Idempotent: packages already installed are skipped; with nothing missing it touches nothing.
# Usage: deploy/install-deps.sh        (as root, or with sudo available)
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config clang-format openssl
  clang libclang-rt-14-dev
  libembree-dev libtbb-dev
  libopenimageio-dev openimageio-tools libopenexr-dev libpng-dev
  libopencv-dev libopencv-contrib-dev libosmesa6-dev
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc
  libsqlite3-dev libabsl-dev libssl-dev zlib1g-dev
  libspdlog-dev libfmt-dev libcli11-dev nlohmann-json3-dev
  libtinyobjloader-dev libtinygltf-dev libzip-dev libtomlplusplus-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  prometheus-cpp-dev
  python3 python3-venv
  slurm-wlm munge
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
  "$(dirname "$0")/install-go-tools.sh"
  exec "$(dirname "$0")/install-python.sh"
fi

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
  sudo_cmd=(sudo)
fi
echo "install-deps: installing ${missing[*]}"
"${sudo_cmd[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install-deps: done"
"$(dirname "$0")/install-go-tools.sh"
exec "$(dirname "$0")/install-python.sh"
