#!/usr/bin/env bash
# entropy-pilot's bars: relMSE against uniform at equal average spp, over 4
# seeds, on both scenes at 60 and 256 spp (256x256, max-depth 8), with the
# --score variance control, and the per-channel mean ratio to the Mitsuba
# reference (the bias). Prints one line per render and the ratios.
# Usage: docs/bench/entropy_pilot.sh REF_DIR   (box-4096.exr, mirror-8192.exr)
set -euo pipefail
ref=${1:?reference folder}
cd "$(dirname "$0")/../.."
cargo build --release -q
tmp=$(mktemp -d)
for s in box:cornell-box:box-4096 mirror:cornell-mirror:mirror-8192; do
  IFS=: read -r tag scene refname <<<"$s"
  for spp in 60 256; do
    for seed in 1 2 3 4; do
      for cfg in "uniform" "entropy-pilot" "entropy-pilot --score variance"; do
        name=$(echo "$cfg" | tr ' ' '_')
        out="$tmp/$tag-$spp-$seed-$name.exr"
        t=$( { /usr/bin/time -f %e ./target/release/coordinator render "scenes/$scene.gltf" -o "$out" --sampler $cfg \
              --spp "$spp" --seed "$seed" --max-depth 8 -q --direct >/dev/null; } 2>&1 | tail -1)
        m=$(./target/release/coordinator compare "$out" "$ref/$refname.exr")
        echo "$tag spp=$spp seed=$seed $name seconds=$t $m"
      done
    done
  done
done | tee "$tmp/all.txt"
python3 - "$tmp/all.txt" <<'PY'
import re, sys, collections
rel = collections.defaultdict(list); secs = collections.defaultdict(list); ratio = collections.defaultdict(list)
for line in open(sys.argv[1]):
    tag, spp, seed, name = line.split()[:4]
    key = (tag, spp.split('=')[1], name)
    rel[key].append(float(re.search(r'relMSE (\S+)', line).group(1)))
    secs[key].append(float(re.search(r'seconds=(\S+)', line).group(1)))
    ratio[key] += [float(x) for x in re.search(r'mean A/B (\S+) (\S+) (\S+)', line).groups()]
mean = lambda v: sum(v) / len(v)
for (tag, spp, name) in sorted(rel):
    u = (tag, spp, 'uniform')
    print(f"{tag:6} spp {spp:>3} {name:30} relMSE {mean(rel[(tag,spp,name)]):.4e}  ratio to uniform {mean(rel[(tag,spp,name)])/mean(rel[u]):.3f}"
          f"  at equal time {mean(rel[(tag,spp,name)])*mean(secs[(tag,spp,name)])/(mean(rel[u])*mean(secs[u])):.3f}"
          f"  mean/ref {min(ratio[(tag,spp,name)]):.4f}..{max(ratio[(tag,spp,name)]):.4f}  {mean(secs[(tag,spp,name)]):.2f} s")
PY
rm -rf "$tmp"
