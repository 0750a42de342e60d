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
image="localhost/entropy-tree-worker:${TAG:-0.1}"
worker_args=(--coordinator http://127.0.0.1:7178)
if ! "$engine" run --rm --network host "$image" "${worker_args[@]}"; then
  # some sandboxes forbid the rlimits podman always sets; run the same
  # image's filesystem with runc directly, without rlimits, on the host network
  echo "(the engine could not start the container; running the image with runc, no rlimits)"
  bundle="$work/bundle"; mkdir -p "$bundle/rootfs"
  cid=$("$engine" create "$image"); "$engine" export "$cid" | tar -C "$bundle/rootfs" -x; "$engine" rm "$cid" >/dev/null
  (cd "$bundle" && runc spec)
  python3 - "$bundle/config.json" "${worker_args[@]}" <<'PY'
import json, sys
path, args = sys.argv[1], sys.argv[2:]
s = json.load(open(path))
s["process"].update(args=["/usr/local/bin/worker", *args], terminal=False, user={"uid": 65534, "gid": 65534},
                    env=["XDG_CACHE_HOME=/tmp/cache", "NO_COLOR=1"])
s["process"].pop("rlimits", None)
s["root"]["readonly"] = False
s["linux"]["namespaces"] = [n for n in s["linux"]["namespaces"] if n["type"] != "network"]
json.dump(s, open(path, "w"))
PY
  (cd "$bundle" && runc run "etw-check-$$")
fi
wait "$coord"
digest() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["image_digest"])' "$1"; }
echo "embedded  $(digest "$work/ref.json")"
echo "container $(digest "$work/c.json")"
[ "$(digest "$work/ref.json")" = "$(digest "$work/c.json")" ] && echo "all checks passed"
