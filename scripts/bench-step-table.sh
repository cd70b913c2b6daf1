#!/usr/bin/env bash
# The README's speed table: median of RUNS runs of `swp bench step` per size (release build).
# Usage: scripts/bench-step-table.sh [extra swp bench step flags…]
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${RUNS:-5}
cargo build --release --quiet --bin swp
echo "| particles | particle-steps/s (median of $RUNS) | ms per step |"
echo "|---|---|---|"
for n in 16384 32768 65536 262144; do
  for _ in $(seq "$RUNS"); do
    ./target/release/swp bench step --particles "$n" --steps 30 --json "$@"
  done | python3 -c '
import json, statistics, sys
runs = [json.loads(line) for line in sys.stdin]
rate = statistics.median(r["particle_steps_per_s"] for r in runs)
ms = statistics.median(1e3 * r["seconds"] / r["steps"] for r in runs)
n = runs[0]["particles"]
print(f"| {n:,} | {rate / 1e6:.1f} M | {ms:.2f} |")'
done
