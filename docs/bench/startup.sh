#!/usr/bin/env bash
# Whole-process start-up and peak memory of `render`, embedded (the default:
# the gRPC server with its in-process worker) and --direct, for this build
# and optionally a baseline binary, alternating. A short render, so that the
# figures are mostly loading: parse, environment tables, package, BVH.
# Usage:
#   [BASE=/path/to/old/coordinator] [ROUNDS=2] docs/bench/startup.sh SCENE [render flags…]
# e.g. under a user-sized sky (scenes/make_sky.py writes one):
#   python3 scenes/make_sky.py /tmp/sky4k.hdr --width 4096 --height 2048
#   BASE=… docs/bench/startup.sh scenes/materials.gltf --environment /tmp/sky4k.hdr
set -euo pipefail
cd "$(dirname "$0")/../.."
scene=${1:?usage: startup.sh SCENE [render flags…]}; shift
NEW=${NEW:-target/release/coordinator}
rounds=${ROUNDS:-2}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
bins=("$NEW"); [ -n "${BASE:-}" ] && bins=("$BASE" "$NEW")
for round in $(seq "$rounds"); do
  for bin in "${bins[@]}"; do
    for mode in embedded direct; do
      flags=(); [ "$mode" = direct ] && flags=(--direct)
      /usr/bin/time -f "%e %M" -o "$tmp/t" "$bin" render "$scene" "$@" -o "$tmp/o.exr" --width 128 --height 128 \
        --spp 16 --sampler uniform -q "${flags[@]}" >/dev/null 2>&1
      read -r secs kb < "$tmp/t"
      printf 'round %s %-40s %-8s %6.2f s  peak %5d MiB\n' "$round" "$bin" "$mode" "$secs" $((kb / 1024))
    done
  done
done
