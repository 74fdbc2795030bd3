#!/usr/bin/env bash
# The Python side: a virtual environment at ./.venv (or $RENDERNODE_VENV) with what the Python
# client builds and runs with (client/python/requirements.txt) and OpenCue's packages for the
# OpenCue integration and its end-to-end test (integrations/opencue/requirements.txt), from
# PyPI through pip.
# Idempotent: nothing is downloaded when the environment already holds those versions.
# Usage: deploy/install-python.sh      (called by deploy/install-deps.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${RENDERNODE_VENV:-$PWD/.venv}"
requirements=(client/python/requirements.txt integrations/opencue/requirements.txt)
stamp="$venv/.rendernode-requirements"
want="$(cat "${requirements[@]}" | sha256sum | cut -d' ' -f1)"
if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  echo "install-python: $venv is up to date"
  exit 0
fi
if [ ! -x "$venv/bin/python" ]; then
  /usr/bin/python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip
for r in "${requirements[@]}"; do
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -r "$r"
done
echo "$want" > "$stamp"
echo "install-python: $venv ready"
