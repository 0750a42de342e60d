#!/usr/bin/env bash
# --sequence qmc against --sequence random: relMSE to a reference over 4
# seeds at 64 and 256 spp, 256x256, max-depth 8, for uniform and the
# adaptive default, per scene; the per-channel mean ratio shows bias.
# Usage: docs/bench/qmc.sh REF_DIR [SCENE…]   (REF_DIR as for adaptive.sh)
set -euo pipefail
ref=${1:?reference folder}; shift
scenes=("${@:-cornell-box cornell-mirror glass textured}")
cd "$(dirname "$0")/../.."
cargo build --release -q
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for scene in ${scenes[@]}; do
  for spp in 64 256; do
    for seed in 1 2 3 4; do
      for sampler in ${SAMPLERS:-uniform adaptive}; do
        for sequence in random qmc; do
          out="$tmp/o.exr"
          t0=$(date +%s.%N)
          ./target/release/coordinator render "scenes/$scene.gltf" -o "$out" --sampler $sampler --spp "$spp" \
            --seed "$seed" --sequence $sequence --max-depth 8 -q --direct >/dev/null
          t1=$(date +%s.%N)
          echo "$scene spp=$spp seed=$seed $sampler/$sequence seconds=$(python3 -c "print($t1-$t0)") $(./target/release/coordinator compare "$out" "$ref/$scene.exr")"
        done
      done
    done
  done
done | tee "$tmp/all.txt"
python3 - "$tmp/all.txt" <<'PY'
import re, sys, collections, statistics as st
rel = collections.defaultdict(list); secs = collections.defaultdict(list); ratio = collections.defaultdict(list)
for line in open(sys.argv[1]):
    scene, spp, seed, name = line.split()[:4]
    key = (scene, int(spp.split('=')[1]), name)
    rel[key].append(float(re.search(r'relMSE (\S+)', line).group(1)))
    secs[key].append(float(re.search(r'seconds=(\S+)', line).group(1)))
    ratio[key] += [float(x) for x in re.search(r'mean A/B (\S+) (\S+) (\S+)', line).groups()]
m = st.mean
print("| scene | spp | sampler | relMSE random | relMSE qmc | ratio (equal spp) | seeds' range | ratio (equal time) | mean ratio (qmc) |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
for (scene, spp, name) in sorted(rel):
    sampler, seq = name.split('/')
    if seq != 'qmc': continue
    r, q = (scene, spp, sampler + '/random'), (scene, spp, name)
    per_seed = [x / y for x, y in zip(rel[q], rel[r])]
    eq_time = m(rel[q]) * m(secs[q]) / (m(rel[r]) * m(secs[r]))
    print(f"| {scene} | {spp} | {sampler} | {m(rel[r]):.3e} | {m(rel[q]):.3e} | {m(rel[q])/m(rel[r]):.3f} | {min(per_seed):.3f}–{max(per_seed):.3f} | {eq_time:.3f} | {min(ratio[q]):.4f}–{max(ratio[q]):.4f} |")
PY
