#!/usr/bin/env bash
# Rewrites every C++ source in place with the project's .clang-format.
set -euo pipefail
cd "$(dirname "$0")/.."
find common renderer db server client tests bench fuzz \( -name '*.h' -o -name '*.cc' \) -print0 |
  xargs -0 clang-format -i --style=file
