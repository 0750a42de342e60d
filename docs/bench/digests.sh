#!/usr/bin/env bash
# Prints the image digest (RGB bits + sample counts) of a small render per
# sampler and shipped scene. A refactor that must not change behaviour shows
# the same lines before and after:  bash docs/bench/digests.sh > before.txt
# (SEQUENCE=random reproduces docs/bench/digests-main.txt, the images of
# the keyed-random sequence that was the only one before QMC).
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=${BIN:-target/release/coordinator}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
for scene in cornell-box cornell-mirror; do
  for sampler in ${SAMPLERS:-uniform entropy binary-entropy classic variance entropy-pilot}; do
    "$BIN" render "scenes/$scene.gltf" --sampler "$sampler" --width 64 --height 48 --spp 32 \
      --max-depth 6 --tile-size 16 --sequence "${SEQUENCE:-qmc}" --direct -q -o "$OUT/i.exr" --report "$OUT/r.json" >/dev/null 2>&1
    printf '%-15s %-15s %s\n' "$scene" "$sampler" \
      "$(python3 -c 'import json,sys; r=json.load(open(sys.argv[1])); print(r["image_digest"], "spp=%.3f" % r["average_spp"])' "$OUT/r.json")"
  done
done
