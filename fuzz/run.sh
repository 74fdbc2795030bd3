#!/usr/bin/env bash
# Builds the libFuzzer targets with clang and runs each for SECONDS (default 20) on a scratch
# copy of its checked-in seed corpus (fuzz/corpus/<target>; the seeds are never modified).
# A crash, sanitizer report, leak or timeout fails the run and leaves the input under
# <build>/artifacts/<target>/. Longer runs: fuzz/run.sh 3600 (see README, "Fuzzing").
set -euo pipefail
seconds=${1:-20}
src=$(cd "$(dirname "$0")/.." && pwd)
build=${RENDERNODE_FUZZ_BUILD:-$src/build/fuzz}
cmake -S "$src/fuzz" -B "$build" -G Ninja -DCMAKE_CXX_COMPILER=clang++ > /dev/null
cmake --build "$build"
for target in scene_parser gltf_import bundle_reader obj_loader obj_reader image_header shade_graph; do
  scratch=$(mktemp -d)
  artifacts="$build/artifacts/$target"
  mkdir -p "$artifacts"
  echo "fuzz: $target for ${seconds}s"
  if ! RENDERNODE_SOURCE_DIR="$src" LSAN_OPTIONS="suppressions=$src/fuzz/lsan.supp" \
      "$build/fuzz_$target" -max_total_time="$seconds" \
      -timeout=10 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 \
      -artifact_prefix="$artifacts/" "$scratch" "$src/fuzz/corpus/$target" 2> "$build/$target.log"; then
    tail -n 60 "$build/$target.log"
    echo "fuzz: $target FAILED; the input is in $artifacts" >&2
    rm -rf "$scratch"
    exit 1
  fi
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$build/$target.log" || true
  rm -rf "$scratch"
done
echo "fuzz: no crash"
