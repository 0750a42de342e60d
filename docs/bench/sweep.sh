#!/usr/bin/env bash
# The speed/accuracy sweep of BENCHMARKS.md: every sampler x budget on both
# shipped scenes at 256x256, max-depth 8, against the Mitsuba references.
# Usage: docs/bench/sweep.sh REF_DIR OUT_DIR   (REF_DIR holds box-4096.exr, mirror-8192.exr)
set -euo pipefail
ref=${1:?reference folder}; out=${2:?output folder}
cd "$(dirname "$0")/../.."
cargo build --release -q
mkdir -p "$out"
for s in box:cornell-box:box-4096 mirror:cornell-mirror:mirror-8192; do
  IFS=: read -r tag scene refname <<<"$s"
  ./target/release/coordinator sweep "scenes/$scene.gltf" --reference "$ref/$refname.exr" \
    --spp 4,8,16,32,60,128,256 --variants -o "$out/sweep-$tag.csv" --plot "$out/sweep-$tag.svg" -q
done
