#!/usr/bin/env bash
# One seed of one issue-4 experiment, reproducibly (docs/RESULTS.md quotes the outputs):
#     benchmarks/issue4/run.sh EXP METHOD SEED [EVAL_WORLD]
# EXP is an example config (foot2d, gait4d, foot2d_simonly, arm2d), METHOD mfes|random|es, SEED an integer.
# The example is copied to runs/issue4/cfg/EXP-sSEED.toml with [experiment] seed = SEED (nothing else changes),
# learned with `mfgait learn` (its config [model]: --no-calibration), reported, and its recommendation
# evaluated with `mfgait evaluate` (15 trials against the default gains, evaluation seeds 1000.., the same for
# every method and seed) in EVAL_WORLD (default proxy). Wall times go to runs/issue4/EXP-METHOD-sSEED.time.
set -euo pipefail
exp=$1; shift
cd "$(dirname "$0")/../.."
exec benchmarks/issue4/run_cfg.sh "examples/$exp.toml" "$@"
