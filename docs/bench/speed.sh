#!/usr/bin/env bash
# Throughput on the Cornell box, 256x256, 256 spp, max-depth 8, all cores:
# ours (whole command; --direct and the embedded gRPC default) against
# Mitsuba 3 (its printed render time, kernel cache warm), in one run,
# alternating, so machine load hits both alike.
# Usage: docs/bench/speed.sh [ORACLE_VENV]   (default ~/.cache/oracle-venv)
set -euo pipefail
venv=${1:-$HOME/.cache/oracle-venv}
cd "$(dirname "$0")/../.."
cargo build --release -q
scene=scenes/cornell-box.gltf
args=(--width 256 --height 256 --max-depth 8)
tmp=$(mktemp -d)
mitsuba() { "$venv/bin/python" ../shared/oracle/render_ref.py "$scene" "$tmp/mi.exr" --spp 256 "${args[@]}" --variant "$1" 2>&1 | grep -o 'render [0-9.]* s, [0-9.e+]* samples/s'; }
ours() {
  local t0 t1; t0=$(date +%s.%N)
  ./target/release/coordinator render "$scene" -o "$tmp/ours.exr" --sampler uniform --spp 256 "${args[@]}" -q "$@" --report "$tmp/r.json" >/dev/null 2>&1
  t1=$(date +%s.%N)
  python3 -c "import json,sys; r=json.load(open('$tmp/r.json')); w=$t1-$t0; print(f'whole command {w:.2f} s, {r[\"traced_paths\"]/w/1e6:.3f} M paths/s, {(r[\"closest_rays\"]+r[\"shadow_rays\"])/w/1e6:.2f} M rays/s ({r[\"closest_rays\"]/r[\"traced_paths\"]:.2f} closest + {r[\"shadow_rays\"]/r[\"traced_paths\"]:.2f} shadow per path)')"
}
mitsuba llvm_ad_rgb >/dev/null   # warm the kernel cache
for round in 1 2; do
  echo "round $round"
  echo "  mitsuba llvm_ad_rgb: $(mitsuba llvm_ad_rgb)"
  echo "  ours --direct:       $(ours --direct)"
  echo "  ours embedded gRPC:  $(ours)"
done
echo "  mitsuba scalar_rgb:  $(mitsuba scalar_rgb)"
rm -rf "$tmp"
