#!/usr/bin/env bash
# Does choosing an ensemble's members by their valid NLL bring back its rescue?
#   bash benchmarks/ensemble_members.sh [results-ensemble] [SEEDS...]
# On a `b2m reproduce --preset paper-ensemble` folder (density seeds 0, 1, 2 per task), for each task: trains
# density seeds 3 and 4 like the preset's (runs that exist are reused), keeps the three of seeds 0-4
# with the best valid NLL (`b2m ensemble --keep 3`; the rule was fixed before any of them was evaluated) in
# runs/density-<task>-top3, and evaluates BC+R with it and `--blend tangent` on each evaluation seed
# (default 0 1 2), 100 episodes per cell, cached by file: pick-and-drop nominal and perturbed with the BC and
# the shifted-action BC, push nominal. Compare with the preset's own ensemble (evals/ and blend/ of the same folder).
set -euo pipefail
R=${1:-results-ensemble}; shift || true
SEEDS=${*:-0 1 2}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/top3; mkdir -p $OUT
source benchmarks/common.sh
top3() {  # task: train seeds 3 and 4, ensemble the best 3 of 0-4 (best first)
  local D=$R/data/$1.hdf5
  for s in 3 4; do train_density $D $RUNS/encoder $RUNS/density-$1-seed$s --seed $s; done
  [ -f $RUNS/density-$1-top3/model.safetensors ] || $B ensemble --members $RUNS/density-$1{,-seed1,-seed2,-seed3,-seed4} \
      --keep 3 --data $D --encoder $RUNS/encoder --out $RUNS/density-$1-top3 --overwrite
  .venv/bin/python -c "import json,sys; m=json.load(open(sys.argv[1])); print(sys.argv[2], 'members:', *m.get('members', []), 'valid NLL', *(round(v, 3) for v in m['member_valid_nll']), '-> ensemble', round(m['valid_nll'], 3))" \
      $RUNS/density-$1-top3/metrics.json $1
}
cell() {  # seed, task, policy, condition
  local f=$OUT/s$1-$3-$4-tangent.json
  [ -f $f ] || $B eval --task $2 --condition $4 --policy $RUNS/$3 --encoder $RUNS/encoder \
      --density $RUNS/density-$2-top3 --blend tangent --seed $1 --out $f > /dev/null
  show $f "seed $1 $3 $4 BC+R tangent, top-3 ensemble:"
}
top3 pick-and-drop
top3 push
for s in $SEEDS; do
  for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
    for c in nominal perturbed; do cell $s pick-and-drop $pol $c; done
  done
  cell $s push bc-push nominal
done
