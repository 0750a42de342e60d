#!/usr/bin/env bash
# The adaptive allocation's headroom per scene: the equal-spp relMSE ratio
# to uniform it would reach knowing every pixel's error exactly (4 uniform
# renders per budget, 256x256, max-depth 8), for --sequence qmc and random.
# Usage: docs/bench/headroom.sh REF_DIR [SCENE…]   (REF_DIR/SCENE.exr, as for qmc.sh)
set -euo pipefail
ref=${1:?reference folder}; shift
scenes=("${@:-cornell-box cornell-mirror caustic-interior}")
cd "$(dirname "$0")/../.."
cargo build --release -q -p coordinator --example allocation_headroom
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for scene in ${scenes[@]}; do
  extra=""; [ "$scene" = materials ] && extra="--environment scenes/sky.hdr"
  for spp in 64 256; do
    for sequence in qmc random; do
      for seed in 1 2 3 4; do
        ./target/release/coordinator render "scenes/$scene.gltf" -o "$tmp/u$seed.exr" --sampler uniform --spp "$spp" \
          --seed "$seed" --sequence $sequence --max-depth 8 -q --direct $extra >/dev/null
      done
      echo "$scene $spp spp $sequence: $(./target/release/examples/allocation_headroom "$ref/$scene.exr" "$spp" "$tmp"/u{1,2,3,4}.exr)"
    done
  done
done
