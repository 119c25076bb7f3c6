#!/usr/bin/env bash
# One seed of a learning run under a disturbance protocol, and its robustness suite:
#     benchmarks/robustness/run_robust.sh CONFIG.toml METHOD SEED
# The config is copied to $OUT/cfg/EXP-sSEED.toml with [experiment] seed = SEED, learned with `mfgait learn`
# (--no-calibration: the config's [model]), and its recommendation evaluated with `mfgait evaluate` in the
# proxy: 15 standard trials under the config's [protocol] (evaluation seeds 1000.., the same draws for both gain
# sets) and the robustness suite, SUITE_TRIALS (25) per class, both against the default gains.
set -euo pipefail
src=$1; exp=$(basename "$src" .toml); method=$2; seed=$3
cd "$(dirname "$0")/../.."
out=${OUT:-runs/robustness}
mkdir -p "$out/cfg"
cfg=$out/cfg/$exp-s$seed.toml
sed -E "s/^seed = [0-9]+$/seed = $seed/" "$src" > "$cfg"
grep -q "^seed = $seed$" "$cfg"
tag=$exp-$method-s$seed
mfgait learn "$cfg" --study "$out/$tag.db" --method "$method" --no-calibration > "$out/$tag.learn.log" 2>&1
mfgait evaluate "$out/$tag.db" --world proxy --trials 15 --workers 1 --obstacle-trials 0 --suite \
    --suite-trials "${SUITE_TRIALS:-25}" --out "$out/$tag-eval" > "$out/$tag.eval.log" 2>&1
tail -n 14 "$out/$tag.eval.log"
