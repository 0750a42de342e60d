#!/usr/bin/env bash
# The adaptive default against uniform on scenes nobody chose: random
# scenes from scenes/make_holdout.py (one per seed), swept like the suite
# (64 and 256 spp, render seeds 1-4, references ours at 2048 spp).
# Use seeds no earlier run used (BENCHMARKS.md lists them), so that the
# sampler is judged on scenes it was not tuned on.
# Usage: docs/bench/holdout.sh OUT_DIR SEED [SEED ...]   (OUT_DIR keeps the
# scenes, the references, holdout.csv and holdout.md; SAMPLERS=uniform,adaptive)
set -euo pipefail
out=${1:?output folder}; shift
[ $# -gt 0 ] || { echo "give at least one scene seed" >&2; exit 2; }
cd "$(dirname "$0")/../.."
cargo build --release -q -p coordinator
python3 scenes/make_holdout.py "$out" "$@"
mkdir -p "$out/references"
./target/release/coordinator sweep --suite "$out" --references "$out/references" \
  --samplers "${SAMPLERS:-uniform,adaptive}" -o "$out/holdout.csv" --images "$out/images" -q
cat "$out/holdout.md"
