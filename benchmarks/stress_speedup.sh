#!/usr/bin/env bash
# Wall time of the same stress search with 1 and 2 worker processes (fresh stores each).
# Two strategies, so both searches evaluate the same points (one bisection point per
# strategy per round); the figure is the ratio of the two wall times.
# Run from the repository root: bash benchmarks/stress_speedup.sh
set -euo pipefail
dir=$(mktemp -d)
for w in 1 2; do
  start=$(date +%s.%N)
  python -m coop_qp.cli stress stress_heavy_payload --vary object.mass=1:20 --allocators alpha,non_squeezing \
    --tol 0.5 --workers "$w" --out "$dir/w$w.jsonl" -q > "$dir/w$w.txt"
  end=$(date +%s.%N)
  runs=$(wc -l < "$dir/w$w.jsonl")
  echo "workers $w: $(echo "$end - $start" | bc) s for $runs runs"
  cat "$dir/w$w.txt"
done
rm -rf "$dir"
