#!/usr/bin/env bash
# One seed of one gait-learning experiment, reproducibly (docs/RESULTS.md quotes the outputs):
#     benchmarks/gait_learning/run.sh EXP METHOD SEED [EVAL_WORLD]
# EXP is an example config (foot2d, gait4d, foot2d_simonly, arm2d), METHOD mfes|random|es, SEED an integer.
# The example is copied to runs/gait_learning/cfg/EXP-sSEED.toml with [experiment] seed = SEED (nothing else changes),
# learned with `mfgait learn` (its config [model]: --no-calibration), reported, and its recommendation
# evaluated with `mfgait evaluate` (15 trials against the default gains, evaluation seeds 1000.., the same for
# every method and seed) in EVAL_WORLD (default proxy). Wall times go to runs/gait_learning/EXP-METHOD-sSEED.time.
set -euo pipefail
exp=$1; shift
cd "$(dirname "$0")/../.."
exec benchmarks/gait_learning/run_cfg.sh "examples/$exp.toml" "$@"
