#!/usr/bin/env bash
# The sample-efficiency comparison of benchmarks/RESULTS.md: every built-in problem, one at a time.
# Usage: benchmarks/run_sample_efficiency.sh [SEEDS] [BUDGET]   (defaults 10 and 60)
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="${1:-10}"
BUDGET="${2:-60}"
# one BLAS thread: the machine is shared, and runs are compared side by side
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1
mkdir -p benchmarks/out
for p in ${PROBLEMS:-currin hartmann3 gp-prior-1d branin park gp-prior-2d forrester}; do
  mfgait bench --problem "$p" --methods mfes,es,ei,random --seeds "$SEEDS" --budget "$BUDGET" \
    --json "benchmarks/out/sample-efficiency-$p.json" > "benchmarks/out/sample-efficiency-$p.txt" \
    2> "benchmarks/out/sample-efficiency-$p.log"
done
