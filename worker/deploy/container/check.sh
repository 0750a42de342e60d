#!/usr/bin/env bash
# Runs a worker container against a coordinator on the host and checks the
# image is bit-identical to the embedded render.
#   bash worker/deploy/container/check.sh   (after assemble.sh)
set -euo pipefail
engine=${ENGINE:-$(command -v podman || command -v docker)}
repo=$(cd "$(dirname "$0")/../../.." && pwd)
cd "$repo"
cargo build --release -q -p coordinator
work=$(mktemp -d); trap 'kill $coord 2>/dev/null || true; rm -rf "$work"' EXIT
args=(scenes/cornell-box.gltf --width 64 --height 64 --tile-size 16 --spp 64 -q)
target/release/coordinator render "${args[@]}" -o "$work/ref.exr" --report "$work/ref.json" >/dev/null
target/release/coordinator render "${args[@]}" -o "$work/c.exr" --report "$work/c.json" \
  --listen 127.0.0.1:7178 --local-workers 0 2> "$work/coordinator.log" &
coord=$!
"$engine" run --rm --network host "localhost/entropy-tree-worker:${TAG:-0.1}" --coordinator http://127.0.0.1:7178
wait "$coord"
digest() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["image_digest"])' "$1"; }
echo "embedded  $(digest "$work/ref.json")"
echo "container $(digest "$work/c.json")"
[ "$(digest "$work/ref.json")" = "$(digest "$work/c.json")" ] && echo "all checks passed"
