#!/usr/bin/env bash
# The gRPC ecosystem's standard tools the suite drives the node with: grpcurl and
# grpc-health-probe, built with `go install` into ./.tools/bin (through the Go module proxy).
# Optional: without Go, or when the proxy cannot be reached, it says so and the tests that need
# them are skipped. Idempotent: tools already there are kept.
# Usage: deploy/install-go-tools.sh      (called by deploy/install-deps.sh)
set -uo pipefail
cd "$(dirname "$0")/.."
bin="$PWD/.tools/bin"
go=$(command -v go || echo /usr/local/go/bin/go)
if [ ! -x "$go" ]; then
  echo "install-go-tools: no Go toolchain: grpcurl and grpc-health-probe tests will be skipped"
  exit 0
fi
mkdir -p "$bin"
for tool in github.com/fullstorydev/grpcurl/cmd/grpcurl@v1.9.3 \
            github.com/grpc-ecosystem/grpc-health-probe@v0.4.63; do
  name=$(basename "${tool%@*}")
  if [ -x "$bin/$name" ]; then
    continue
  fi
  if GOBIN="$bin" "$go" install "$tool" 2>/tmp/install-go-tools.$$.log; then
    echo "install-go-tools: $name installed"
  else
    echo "install-go-tools: could not build $name (its tests will be skipped):"
    tail -3 /tmp/install-go-tools.$$.log
  fi
  rm -f /tmp/install-go-tools.$$.log
done
