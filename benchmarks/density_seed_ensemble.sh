#!/usr/bin/env bash
# The density ensemble (`b2m ensemble --keep 3`, b2m's) over the density seeds of `benchmarks/density_warmup.sh`.
#   bash benchmarks/density_seed_ensemble.sh [results] [SEEDS...]
# On a `b2m reproduce` folder where `DSEEDS="0 1 2 3 4"` densities without warmup exist (density-<task> and
# density-<task>-d1 ... -d4, all on <results>/runs/encoder): keeps the three with the best valid NLL of the five
# (the rule `--preset paper-ensemble` uses, fixed before any of them was evaluated) in runs/density-<task>-d0-4-top3,
# then evaluates BC+R with it, the paper's blend and the tangent blend, in the four pick-and-drop BC+R cells and push
# nominal on the given evaluation seeds (default 3 4; 100 episodes each; JSONs in <results>/density-warmup/,
# named as density_warmup.sh names its cells, with density "top3"). Stages whose output exists are reused.
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-3 4}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/density-warmup; mkdir -p $OUT
source benchmarks/common.sh
for task in pick-and-drop push; do
  ens=$RUNS/density-$task-d0-4-top3
  [ -f $ens/model.safetensors ] || $B ensemble --members $RUNS/density-$task{,-d1,-d2,-d3,-d4} --keep 3 \
      --data $R/data/$task.hdf5 --encoder $RUNS/encoder --out $ens --overwrite
done
cell() {  # seed, task, BC run, condition, blend
  local f=$OUT/s$1-$3-$4-top3$([ $5 = linear ] || echo -$5).json
  [ -f $f ] || $B eval --task $2 --condition $4 --policy $RUNS/$3 --encoder $RUNS/encoder \
      --density $RUNS/density-$2-d0-4-top3 --blend $5 --seed $1 --out $f > /dev/null
  show $f "seed $1 $3 $4 BC+R $5, top-3 of density seeds 0-4:"
}
for blend in linear tangent; do
  for s in $SEEDS; do
    for c in nominal perturbed; do
      for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do cell $s pick-and-drop $pol $c $blend; done
    done
    cell $s push bc-push nominal $blend
  done
done
