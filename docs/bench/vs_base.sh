#!/usr/bin/env bash
# Paths/s of this build against a baseline binary on the shipped scenes, in
# one run, alternating (machine load hits both alike); prints each round and
# the ratio of medians. Usage:
#   BASE=/path/to/old/coordinator docs/bench/vs_base.sh [ROUNDS] [SCENES…]
# NEW_ARGS / BASE_ARGS add flags to one side (e.g. NEW_ARGS="--sequence random"
# to compare with a build from before QMC on the same number source).
# e.g. build main's binary with
#   git worktree add /tmp/base main && (cd /tmp/base && CARGO_TARGET_DIR=/tmp/base-target cargo build --release)
set -euo pipefail
cd "$(dirname "$0")/../.."
BASE=${BASE:?set BASE to the baseline coordinator binary}
NEW=${NEW:-target/release/coordinator}
rounds=${1:-3}; shift || true
scenes=("${@:-scenes/cornell-box.gltf scenes/cornell-mirror.gltf}")
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
rate() {
  local bin=$1 scene=$2; shift 2
  rm -f "$tmp/r.json"
  "$bin" render "$scene" -o "$tmp/o.exr" --sampler uniform --spp 128 --width 256 --height 256 --max-depth 8 --direct -q \
    --report "$tmp/r.json" "$@" >/dev/null 2>&1
  python3 -c "import json; r=json.load(open('$tmp/r.json')); print(r['paths_per_second']/1e6)"
}
for scene in ${scenes[@]}; do
  b=(); n=()
  for i in $(seq "$rounds"); do
    b+=("$(rate "$BASE" "$scene" ${BASE_ARGS:-})"); n+=("$(rate "$NEW" "$scene" ${NEW_ARGS:-})")
    echo "$scene round $i: base ${b[-1]} M paths/s, new ${n[-1]} M paths/s"
  done
  python3 -c "
import statistics as s,sys
b=[float(x) for x in '${b[*]}'.split()]; n=[float(x) for x in '${n[*]}'.split()]
print(f'$scene: median base {s.median(b):.3f}, new {s.median(n):.3f} M paths/s, new/base {s.median(n)/s.median(b):.3f}')"
done
