#!/usr/bin/env bash
# The multi-seed runs of the safety acceptance (docs/RESULTS.md (A)-(D), re-run after the gait retune), two at a
# time, each by benchmarks/gait_learning/run_cfg.sh (learn with the config as written, report, evaluate 15 proxy trials
# against the default gains, 5 long trials, OBSTACLE_TRIALS obstacle trials per gain set):
#     OUT=runs/safety/evidence OBSTACLE_TRIALS=5 benchmarks/safety/evidence.sh [JOBS]
# With a second argument "-", the jobs (config method seed, a line each) are read from stdin instead of the list below.
set -euo pipefail
cd "$(dirname "$0")/../.."
jobs=${1:-2}
list() {
  for s in 0 1 2 3 4; do
    for m in mfes random es; do echo "examples/foot2d.toml $m $s"; done
  done
  for s in 0 1 2 3 4; do
    for m in mfes random es; do echo "benchmarks/gait_learning/variants/foot2d_push.toml $m $s"; done
  done
  for s in 0 1 2 3 4; do
    for m in mfes random es; do echo "examples/gait4d.toml $m $s"; done
  done
  for s in 0 1 2; do echo "examples/foot2d_simonly.toml es $s sim"; done   # evaluated in the sim world
}
if [ "${2:-}" = "-" ]; then cat; else list; fi | xargs -P "$jobs" -L 1 nice -n 10 benchmarks/gait_learning/run_cfg.sh
