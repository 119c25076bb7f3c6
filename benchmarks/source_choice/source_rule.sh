#!/usr/bin/env bash
# MF-ES's source rule on gait4d at the honest ratio u_real / u_sim = 3:
#     benchmarks/source_choice/source_rule.sh RULE SEED [MAX_ITER]
# RULE threshold (the default, Kandasamy et al.'s fidelity threshold) or dh ((4.21) alone). examples/gait4d.toml
# is copied to runs/source_choice/gait4d-u3-RULE-sSEED.toml with [sources] real = 3.0, rule = RULE, [experiment]
# seed = SEED and [stop] max_iter = MAX_ITER (default 150); learned (its config's [model], no calibration
# file) and evaluated (15 proxy trials against the default gains). Prints the number of real experiments, the
# first real evaluation's number and the evaluation's improvement line.
set -euo pipefail
rule=$1; seed=$2; iters=${3:-150}
cd "$(dirname "$0")/../.."
out=runs/source_choice; mkdir -p "$out"
tag=gait4d-u3-$rule-s$seed; cfg=$out/$tag.toml
sed -E -e "s/^seed = [0-9]+$/seed = $seed/" -e "s/^real = [0-9.]+$/real = 3.0\nrule = \"$rule\"/" \
    -e "s/^max_iter = [0-9]+$/max_iter = $iters/" examples/gait4d.toml > "$cfg"
grep -q "^rule = \"$rule\"$" "$cfg"
rm -f "$out/$tag.db"
nice -n 10 python -m mfgait.cli learn "$cfg" --study "$out/$tag.db" --workers 1 > "$out/$tag.learn.log" 2>&1 \
    || { tail -n 3 "$out/$tag.learn.log"; exit 1; }
nice -n 10 python -m mfgait.cli evaluate "$out/$tag.db" --world proxy --trials 15 --workers 1 \
    --out "$out/$tag-eval" > "$out/$tag.eval.log" 2>&1
python benchmarks/safety/count_real.py "$out/$tag.db"
grep "improvement of optimized" "$out/$tag.eval.log"
