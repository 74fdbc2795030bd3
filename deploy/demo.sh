#!/usr/bin/env bash
# The demo: installs and builds, starts rendernoded with its embedded defaults (loopback port
# 50651, state under ~/.local/state/rendernode), renders the bundled Cornell box through the CLI
# with a progress bar, prints where the EXR/PNG outputs are and the frame's statistics, and
# stops the daemon with SIGTERM.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh --target rendernoded rendernode

daemon=build/server/rendernoded
cli=build/client/rendernode
if "$cli" status >/dev/null 2>&1; then
  echo "demo: a rendernoded is already listening on 127.0.0.1:50651; stop it first" >&2
  exit 1
fi

log=$(mktemp -t rendernoded-demo.XXXXXX.log)
"$daemon" 2>"$log" &
pid=$!
trap 'kill -TERM "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true' EXIT

# Wait (bounded) until the node answers.
for _ in $(seq 1 100); do
  if "$cli" status >/dev/null 2>&1; then
    break
  fi
  if ! kill -0 "$pid" 2>/dev/null; then
    echo "demo: rendernoded failed to start:" >&2
    cat "$log" >&2
    exit 1
  fi
  sleep 0.1
done
"$cli" status

"$cli" render scenes/cornell-box/scene.json --spp 256 --resolution 256x256

kill -TERM "$pid"
wait "$pid"
trap - EXIT
echo "demo: rendernoded stopped (log: $log)"
