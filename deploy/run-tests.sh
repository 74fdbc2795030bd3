#!/usr/bin/env bash
# Installs, builds and runs the whole test suite (GoogleTest via ctest, plus the format check).
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh
cd build
ctest -j"$(nproc)" --output-on-failure --timeout 900
