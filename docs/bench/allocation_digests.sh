#!/usr/bin/env bash
# Prints allocation_bench's counts digest for eleven image sizes, budgets
# and noise fields. A change to the allocation that must not alter any
# pixel's count prints the same lines before and after:
#   BENCH=/path/to/old/allocation_bench bash docs/bench/allocation_digests.sh > before.txt
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${BENCH:-}" ]; then
  cargo build --release -q -p worker --example allocation_bench
  BENCH=target/release/examples/allocation_bench
fi
for cfg in "1 64 1 0" "7 64 1 0" "7 64 1 1" "200 17 1 0" "200 17 1 1" "256 64 1 0" "256 64 1 1" \
  "256 256 1 0" "256 256 1 1" "333 32 1 1" "1024 64 1 1"; do
  # shellcheck disable=SC2086
  echo "$cfg $("$BENCH" $cfg 2>/dev/null | tail -1 | sed 's/.*digest //')"
done
