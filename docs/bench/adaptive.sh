#!/usr/bin/env bash
# The adaptive sampler against uniform at equal spp and at equal time:
# relMSE to a reference, 4 seeds, 64 and 256 spp, 256x256, max-depth 8,
# per scene of the suite; the per-channel mean ratio shows bias.
# Usage: docs/bench/adaptive.sh REF_DIR [SCENE…]
#   REF_DIR holds <scene>.exr references (Mitsuba for the boxes, our uniform
#   at 4096 spp for the others; see BENCHMARKS.md for how each was made).
set -euo pipefail
ref=${1:?reference folder}; shift
scenes=("${@:-cornell-box cornell-mirror glass textured}")
cd "$(dirname "$0")/../.."
cargo build --release -q
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for scene in ${scenes[@]}; do
  for spp in ${SPPS:-64 256}; do
    for seed in 1 2 3 4; do
      for sampler in uniform adaptive; do
        out="$tmp/o.exr"
        t0=$(date +%s.%N)
        ./target/release/coordinator render "scenes/$scene.gltf" -o "$out" --sampler $sampler --spp "$spp" \
          --seed "$seed" --max-depth 8 -q --direct --report "$tmp/r.json" >/dev/null
        t1=$(date +%s.%N)
        beta=$(python3 -c "import json; a=json.load(open('$tmp/r.json')).get('allocation'); print(a['beta'] if a else '-')")
        echo "$scene spp=$spp seed=$seed $sampler seconds=$(python3 -c "print($t1-$t0)") beta=$beta $(./target/release/coordinator compare "$out" "$ref/$scene.exr")"
      done
    done
  done
done | tee "$tmp/all.txt"
python3 - "$tmp/all.txt" <<'PY'
import re, sys, collections, statistics as st
rel = collections.defaultdict(list); secs = collections.defaultdict(list); ratio = collections.defaultdict(list); betas = collections.defaultdict(list)
for line in open(sys.argv[1]):
    scene, spp, seed, name = line.split()[:4]
    key = (scene, int(spp.split('=')[1]), name)
    rel[key].append(float(re.search(r'relMSE (\S+)', line).group(1)))
    secs[key].append(float(re.search(r'seconds=(\S+)', line).group(1)))
    ratio[key] += [float(x) for x in re.search(r'mean A/B (\S+) (\S+) (\S+)', line).groups()]
    b = re.search(r'beta=(\S+)', line).group(1)
    if b != '-': betas[key].append(float(b))
m = st.mean
print("| scene | spp | relMSE uniform | relMSE adaptive | ratio (equal spp) | seeds' range | ratio (equal time) | β | mean ratio (adaptive) |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for (scene, spp, name) in sorted(rel):
    if name != 'adaptive': continue
    u, a = (scene, spp, 'uniform'), (scene, spp, 'adaptive')
    per_seed = [x / y for x, y in zip(rel[a], rel[u])]
    eq_time = m(rel[a]) * m(secs[a]) / (m(rel[u]) * m(secs[u]))
    print(f"| {scene} | {spp} | {m(rel[u]):.3e} | {m(rel[a]):.3e} | {m(rel[a])/m(rel[u]):.3f} | {min(per_seed):.3f}–{max(per_seed):.3f} | {eq_time:.3f} | {min(betas[a]):.1f}–{max(betas[a]):.1f} | {min(ratio[a]):.4f}–{max(ratio[a]):.4f} |")
PY
