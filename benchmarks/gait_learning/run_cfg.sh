#!/usr/bin/env bash
# One seed of one gait-learning experiment, reproducibly (docs/RESULTS.md quotes the outputs):
#     benchmarks/gait_learning/run_cfg.sh CONFIG.toml METHOD SEED [EVAL_WORLD]
# As run.sh, for any config (e.g. benchmarks/gait_learning/variants/*.toml); EXP is its stem. METHOD mfes|random|es, SEED an integer.
# The example is copied to runs/gait_learning/cfg/EXP-sSEED.toml with [experiment] seed = SEED (nothing else changes),
# learned with `mfgait learn` (its config [model]: --no-calibration), reported, and its recommendation
# evaluated with `mfgait evaluate` (15 trials against the default gains, evaluation seeds 1000.., the same for
# every method and seed) in EVAL_WORLD (default proxy). Wall times go to runs/gait_learning/EXP-METHOD-sSEED.time.
# SET="SECTION.KEY=VALUE ..." passes each as `mfgait learn --set` (use another OUT for each variant).
set -euo pipefail
src=$1; exp=$(basename "$src" .toml); method=$2; seed=$3; world=${4:-proxy}
cd "$(dirname "$0")/../.."
out=${OUT:-runs/gait_learning}
mkdir -p "$out/cfg"
cfg=$out/cfg/$exp-s$seed.toml
tmp=$(mktemp "$cfg.XXXX")  # written atomically: two jobs of one seed may start together
sed -E "s/^seed = [0-9]+$/seed = $seed/" "$src" > "$tmp"
grep -q "^seed = $seed$" "$tmp"
mv "$tmp" "$cfg"
tag=$exp-$method-s$seed
if [ -n "${SKIP_DONE:-}" ] && [ -e "$out/$tag.learn.log" ]; then echo "$tag: already run or running, skipped"; exit 0; fi
study=$out/$tag.db
t0=$(date +%s.%N)
sets=()
for kv in ${SET:-}; do sets+=(--set "$kv"); done  # SET="safety.p_fall_real=0.01 ...": config values for this run
mfgait learn "$cfg" --study "$study" --method "$method" --no-calibration ${sets[@]+"${sets[@]}"} --report "$out/$tag-report" > "$out/$tag.learn.log" 2>&1
t1=$(date +%s.%N)
mfgait evaluate "$study" --world "$world" --trials 15 --workers 1 --obstacle-trials "${OBSTACLE_TRIALS:-1}" --out "$out/$tag-eval" > "$out/$tag.eval.log" 2>&1
t2=$(date +%s.%N)
python - "$t0" "$t1" "$t2" > "$out/$tag.time" <<'PY'
import json, sys
t0, t1, t2 = map(float, sys.argv[1:])
print(json.dumps({"learn_wall_s": round(t1 - t0, 1), "evaluate_wall_s": round(t2 - t1, 1)}))
PY
cat "$out/$tag.time"
