#!/usr/bin/env bash
# The big-scene benchmark (issue 12, item 3): a generated scene of ~2.4 M
# triangles (scenes/make_big.py), ours against Mitsuba 3 (llvm_ad_rgb) and
# Blender Cycles (the oracles, when their venvs exist), alternating, ROUNDS rounds; the Cornell
# box's rays per second in the same run for the scaling bar.
# Usage: docs/bench/big.sh [GRID] [ROCKS]   (ROUNDS=2 SPP=16 by default)
set -euo pipefail
cd "$(dirname "$0")/../.."
grid=${1:-1024}; rocks=${2:-600}; rounds=${ROUNDS:-2}; spp=${SPP:-16}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cargo build --release -q -p coordinator
python3 scenes/make_big.py "$tmp/big.glb" --grid "$grid" --rocks "$rocks"
venv=${ORACLE_VENV:-$HOME/.cache/oracle-venv}
oracle=../shared/oracle/render_ref.py
common=(--width 256 --height 256 --max-depth 8)
for round in $(seq "$rounds"); do
  /usr/bin/time -f "%M" -o "$tmp/rss" ./target/release/coordinator render "$tmp/big.glb" -o "$tmp/ours.exr" \
    "${common[@]}" --spp "$spp" --sampler uniform --direct -q --report "$tmp/big.json" >/dev/null
  python3 - "$tmp/big.json" "$(cat "$tmp/rss")" "$round" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); rss = int(sys.argv[2]) * 1024; p = r["preparation"]; n = p["triangles"]
rays = r["closest_rays"] + r["shadow_rays"]
print(f"round {sys.argv[3]} ours: {n} triangles; parse {p['parse_seconds']:.2f} s; BVH + lights {p['build_seconds']:.2f} s "
      f"({p['build_seconds'] / n * 1e6:.2f} s per M triangles); peak RSS {rss / 2**20:.0f} MiB = {rss / n:.0f} B per triangle; "
      f"first tile {r['first_result_seconds']:.3f} s after the start of rendering; render {r['seconds']:.2f} s, "
      f"{r['paths_per_second'] / 1e6:.3f} M paths/s, {rays / r['traced_paths']:.2f} rays per path, {rays / r['seconds'] / 1e6:.2f} M rays/s")
PY
  if [ -x "$venv/bin/python" ] && [ -f "$oracle" ]; then
    /usr/bin/time -f "%M" -o "$tmp/rss" "$venv/bin/python" "$oracle" "$tmp/big.glb" "$tmp/mi.exr" "${common[@]}" --spp "$spp" \
      --variant llvm_ad_rgb >"$tmp/mi.log" 2>&1
    echo "round $round mitsuba: $(grep -E '^load' "$tmp/mi.log"); peak RSS $(( $(cat "$tmp/rss") / 1024 )) MiB"
  fi
  cycles_venv=${ORACLE_CYCLES_VENV:-$HOME/.cache/oracle-cycles-venv}
  if [ -x "$cycles_venv/bin/python" ] && [ -f ../shared/oracle/cycles_ref.py ]; then
    /usr/bin/time -f "%M" -o "$tmp/rss" "$cycles_venv/bin/python" ../shared/oracle/cycles_ref.py "$tmp/big.glb" "$tmp/cy.exr" \
      "${common[@]}" --spp "$spp" >"$tmp/cy.log" 2>&1
    echo "round $round cycles: $(grep -E '^load' "$tmp/cy.log"); peak RSS $(( $(cat "$tmp/rss") / 1024 )) MiB"
  fi
  ./target/release/coordinator render scenes/cornell-box.gltf -o "$tmp/box.exr" "${common[@]}" --spp "$spp" \
    --sampler uniform --direct -q --report "$tmp/box.json" >/dev/null
  python3 -c "
import json; r = json.load(open('$tmp/box.json')); rays = r['closest_rays'] + r['shadow_rays']
print(f'round $round box: {r[\"paths_per_second\"] / 1e6:.3f} M paths/s, {rays / r[\"traced_paths\"]:.2f} rays per path, {rays / r[\"seconds\"] / 1e6:.2f} M rays/s')"
done
[ -f "$tmp/mi.exr" ] && ./target/release/coordinator compare "$tmp/ours.exr" "$tmp/mi.exr" | sed 's/^/ours vs mitsuba: /'
[ -f "$tmp/cy.exr" ] && ./target/release/coordinator compare "$tmp/ours.exr" "$tmp/cy.exr" | sed 's/^/ours vs cycles: /'
