#!/usr/bin/env bash
# Instanced meshes kept (two-level BVH) against flattened: one generated
# scene of a terrain and ROCKS placements of one 512-triangle rock through
# EXT_mesh_gpu_instancing (scenes/make_big.py --instanced), rendered with
# --instances keep and --instances flatten, alternating, ROUNDS rounds;
# load, peak RSS, paths/s and BVH tests per ray, then the two images compared.
# Usage: docs/bench/instances.sh [ROCKS] [GRID]   (ROUNDS=2 SPP=16 by default)
set -euo pipefail
cd "$(dirname "$0")/../.."
rocks=${1:-20000}; grid=${2:-64}; rounds=${ROUNDS:-2}; spp=${SPP:-16}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cargo build --release -q -p coordinator
python3 scenes/make_big.py "$tmp/forest.glb" --grid "$grid" --rocks "$rocks" --instanced
for round in $(seq "$rounds"); do
  for policy in keep flatten; do
    /usr/bin/time -f "%M %e" -o "$tmp/rss" ./target/release/coordinator render "$tmp/forest.glb" -o "$tmp/$policy.exr" \
      --width 256 --height 256 --max-depth 8 --spp "$spp" --sampler uniform --direct -q --instances "$policy" \
      --report "$tmp/$policy.json" >/dev/null
    python3 - "$tmp/$policy.json" "$(cat "$tmp/rss")" "$round" "$policy" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); rss_kib, wall = sys.argv[2].split(); rss = int(rss_kib) * 1024; p = r["preparation"]
n, rays = p["triangles"], r["closest_rays"] + r["shadow_rays"]
tests = (r["bvh_node_tests"] + r["bvh_group_tests"]) / rays
print(f"round {sys.argv[3]} {sys.argv[4]:>7}: {n} triangles drawn, {p['stored_triangles']} held, {p['instances']} instances; "
      f"parse {p['parse_seconds']:.2f} s, BVH {p['build_seconds']:.2f} s; peak RSS {rss / 2**20:.0f} MiB "
      f"({rss / n:.0f} B per drawn triangle); render {r['seconds']:.2f} s, {r['paths_per_second'] / 1e6:.3f} M paths/s, "
      f"{tests:.1f} BVH tests per ray; whole process {float(wall):.2f} s")
PY
  done
done
./target/release/coordinator compare "$tmp/keep.exr" "$tmp/flatten.exr" | sed 's/^/keep vs flatten: /'
