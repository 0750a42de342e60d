#!/usr/bin/env bash
# The status page in a real browser: starts a render with --status and two
# workers, runs docs/bench/status_browser.py in headless Chromium, and
# writes docs/status-page.png (a screenshot mid-render). Needs Debian's
# chromium and chromium-driver; Selenium and Pillow go into a venv.
#   bash docs/bench/status_browser.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=${VENV:-$HOME/.cache/status-browser-venv}
[ -x "$venv/bin/python" ] || { python3 -m venv "$venv" && "$venv/bin/pip" install -q selenium pillow; }
cargo build --release -q -p coordinator -p worker
work=$(mktemp -d); pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; rm -rf "$work"' EXIT
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
target/release/coordinator render scenes/cornell-mirror.gltf --width 256 --height 192 --tile-size 16 \
  --spp 512 --max-depth 8 --local-workers 0 --png -o "$work/out.exr" -q \
  --status "127.0.0.1:$port" --status-linger 20 2> "$work/coordinator.log" &
pids+=($!)
for _ in $(seq 100); do grep -q "listening on" "$work/coordinator.log" && break; sleep 0.1; done
grpc=$(grep -o 'http://[0-9.:]*' "$work/coordinator.log" | head -1)
for name in farm-a farm-b; do
  target/release/worker --coordinator "$grpc" --threads 1 --name "$name" 2> "$work/$name.log" &
  pids+=($!)
done
"$venv/bin/python" docs/bench/status_browser.py "http://127.0.0.1:$port/" "$work/out.png" farm-a,farm-b docs/status-page.png
