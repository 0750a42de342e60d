#!/usr/bin/env bash
# Parallel efficiency: 2 worker processes × 1 thread against 1 worker × 2
# threads, on one coordinator (--local-workers 0), Cornell box 256×256,
# uniform 128 spp, max-depth 8; alternating, twice. Prints wall seconds.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q --workspace --bins
tmp=$(mktemp -d)
run() { # $1 = workers, $2 = threads each
  local t0 t1 url
  t0=$(date +%s.%N)
  ./target/release/coordinator render scenes/cornell-box.gltf -o "$tmp/o.exr" --sampler uniform --spp 128 --max-depth 8 \
    --local-workers 0 -q 2> "$tmp/c.log" > /dev/null &
  local c=$!
  until url=$(grep -o 'http://[0-9.:]*' "$tmp/c.log" 2>/dev/null); do sleep 0.02; done
  local pids=()
  for _ in $(seq "$1"); do ./target/release/worker --coordinator "$url" --threads "$2" 2>/dev/null & pids+=($!); done
  wait "$c"; for p in "${pids[@]}"; do wait "$p"; done
  t1=$(date +%s.%N)
  python3 -c "print(f'$1 worker(s) x $2 thread(s): {$t1-$t0:.2f} s')"
}
for round in 1 2; do run 2 1; run 1 2; done
rm -rf "$tmp"
