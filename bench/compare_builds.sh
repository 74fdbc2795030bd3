#!/usr/bin/env bash
# Renders every bundled scene with two builds of rendernode and compares the images: the check
# that a change meant to keep behaviour (a refactoring) really does.
#
#   bench/compare_builds.sh OLD_BUILD_DIR NEW_BUILD_DIR [SPP] [WxH]
#
# Each scene renders frames 1-2 locally (--local, 2 threads, fixed seed) at SPP samples (4) and
# WxH (96x72). Beauty EXR, PNG and AOV EXR must be identical byte for byte (except for the
# EXR header's capture date), or else hold the same pixels bit for bit and the same rendernode:
# attributes (files of builds with other image writers); the performance image holds measured
# times and is skipped.
# Exit status 1 on any difference.
set -euo pipefail
cd "$(dirname "$0")/.."
old=${1:?old build directory}
new=${2:?new build directory}
spp=${3:-4}
resolution=${4:-96x72}
work=$(mktemp -d)

# Byte-equal but for "YYYY:MM:DD HH:MM:SS" capture dates (OpenEXR's capDate attribute).
same_bytes() {
  python3 - "$1" "$2" <<'PY'
import re, sys
date = re.compile(rb"\d{4}:\d\d:\d\d \d\d:\d\d:\d\d")
a, b = (date.sub(b"-" * 19, open(p, "rb").read()) for p in sys.argv[1:3])
sys.exit(0 if a == b else 1)
PY
}
# The same pixels, exactly, and the same rendernode: attributes (openimageio-tools).
same_pixels() {
  idiff -q -fail 0 -failpercent 0 -warn 0 "$1" "$2" >/dev/null 2>&1 &&
    [[ "$(iinfo -v "$1" | grep 'rendernode:' || true)" == "$(iinfo -v "$2" | grep 'rendernode:' || true)" ]]
}
trap 'rm -rf "$work"' EXIT

differ=0
printf '%-14s %-28s %s\n' scene file result
for scene in scenes/*/scene.json; do
  name=$(basename "$(dirname "$scene")")
  for side in old new; do
    build=$old
    [[ $side == new ]] && build=$new
    mkdir -p "$work/$side/$name"
    if ! "$build/client/rendernode" render --local --threads 2 --seed 7 --spp "$spp" \
        --resolution "$resolution" --frames 1-2 --out "$work/$side/$name" "$scene" \
        >"$work/$side/$name.log" 2>&1; then
      echo "$name: the $side build failed:" >&2
      cat "$work/$side/$name.log" >&2
      differ=1
    fi
  done
  for file in $(cd "$work/old/$name" && ls); do
    if [[ ! -f "$work/new/$name/$file" ]]; then
      result="MISSING in new"
      differ=1
    elif [[ $file == *pi*.exr || $file == *performance* ]]; then
      result="skipped (measured times)"
    elif same_bytes "$work/old/$name/$file" "$work/new/$name/$file"; then
      result="identical"
    elif same_pixels "$work/old/$name/$file" "$work/new/$name/$file"; then
      result="same pixels and attributes"
    else
      result="DIFFERENT"
      differ=1
    fi
    printf '%-14s %-28s %s\n' "$name" "$file" "$result"
  done
done
exit "$differ"
