#!/usr/bin/env bash
# The adaptive allocation's headroom per scene: the equal-spp relMSE ratio
# to uniform it would reach knowing every pixel's error exactly (4 uniform
# renders per budget, 256x256, max-depth 8), under the error model
# relMSE ∝ n^-α with α = 1 and with α measured from the 64 and 256 spp
# renders, for --sequence qmc and random (SEQUENCES=qmc for one).
# Usage: docs/bench/headroom.sh REF_DIR [SCENE…]   (REF_DIR/SCENE.exr, as for qmc.sh)
set -euo pipefail
ref=${1:?reference folder}; shift
scenes=("${@:-cornell-box cornell-mirror caustic-interior}")
cd "$(dirname "$0")/../.."
cargo build --release -q -p coordinator --example allocation_headroom
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
bound=./target/release/examples/allocation_headroom
for scene in ${scenes[@]}; do
  extra=""; [ "$scene" = materials ] && extra="--environment scenes/sky.hdr"
  for sequence in ${SEQUENCES:-qmc random}; do
    for spp in 64 256; do
      mkdir -p "$tmp/$spp"
      for seed in 1 2 3 4; do
        ./target/release/coordinator render "scenes/$scene.gltf" -o "$tmp/$spp/u$seed.exr" --sampler uniform \
          --spp "$spp" --seed "$seed" --sequence $sequence --max-depth 8 -q --direct $extra >/dev/null
      done
      $bound "$ref/$scene.exr" "$spp" "$tmp/$spp"/u{1,2,3,4}.exr > "$tmp/$spp.txt"
      echo "$scene $spp spp $sequence: $(cat "$tmp/$spp.txt")"
    done
    rate=$(python3 -c "
import re
r = [float(re.search(r'uniform relMSE ([0-9.e+-]+)', open('$tmp/%d.txt' % s).read()).group(1)) for s in (64, 256)]
import math; print(f'{math.log(r[0] / r[1]) / math.log(4):.3f}')")
    for spp in 64 256; do
      echo "$scene $spp spp $sequence: $($bound "$ref/$scene.exr" "$spp" "$tmp/$spp"/u{1,2,3,4}.exr --rate "$rate")"
    done
  done
done
