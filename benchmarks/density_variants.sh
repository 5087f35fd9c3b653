#!/usr/bin/env bash
# Density variants against the default density, in the BC+R cells of the tables.
#   bash benchmarks/density_variants.sh [results] [SEEDS...]
# On the runs of a `b2m reproduce` folder, with its encoder and data:
# - phases3: `b2m train density --phases 3` (b2m's: open before the first close / closed / open after);
# - ens3:    `b2m ensemble` of the default density and the same density trained with seeds 1 and 2
#            (the pick-and-drop seeds are those of `seed_variance.sh ... density`, in <results>/seeds/).
# Runs that exist are reused. Then, for each evaluation seed (default: 0, the tables', and 1), `b2m eval`
# of BC+R with each density: pick-and-drop nominal and perturbed with the BC and the shifted-action BC,
# and push nominal; and the ensemble again with `--blend tangent`. 100 episodes each, cached by file.
# Eval JSONs land in <results>/density-variants/.
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-0 1}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/density-variants; mkdir -p $OUT $R/seeds
source benchmarks/common.sh
train() { local data=$1; shift; train_density $data $RUNS/encoder "$@"; }  # data, out, extra flags...
for task in pick-and-drop push; do
  seeds=$R/seeds/density-s; [ $task = push ] && seeds=$R/seeds/density-push-s
  for s in 1 2; do train $R/data/$task.hdf5 $seeds$s --seed $s; done
  [ -f $RUNS/density-$task-ens3/model.safetensors ] || $B ensemble --members $RUNS/density-$task ${seeds}1 ${seeds}2 \
      --data $R/data/$task.hdf5 --encoder $RUNS/encoder --out $RUNS/density-$task-ens3 --overwrite
done
train $R/data/pick-and-drop.hdf5 $RUNS/density-pick-and-drop-phases3 --phases 3
cell() {  # seed, label, task, policy, density, condition[, blend]
  local s=$1 label=$2 task=$3 pol=$4 den=$5 c=$6 blend=${7:-linear}
  local f=$OUT/s$1-$2-$5-$6$([ $blend = linear ] || echo -$blend).json
  [ -f $f ] || $B eval --task $task --condition $c --policy $RUNS/$pol --encoder $RUNS/encoder \
      --density $RUNS/$den --blend $blend --seed $s --out $f > /dev/null
  show $f "seed $s $label $den $c $blend:"
}
for s in $SEEDS; do
  for den in density-pick-and-drop density-pick-and-drop-phases3 density-pick-and-drop-ens3; do
    for c in nominal perturbed; do
      cell $s bc pick-and-drop bc-pick-and-drop $den $c
      cell $s shifted pick-and-drop bc-pick-and-drop-shift1 $den $c
    done
  done
  for den in density-push density-push-ens3; do cell $s push push bc-push $den nominal; done
  # the ensemble with b2m's tangent blend (the default density's tangent cells: blend_variants.sh)
  for c in nominal perturbed; do
    cell $s bc pick-and-drop bc-pick-and-drop density-pick-and-drop-ens3 $c tangent
    cell $s shifted pick-and-drop bc-pick-and-drop-shift1 density-pick-and-drop-ens3 $c tangent
  done
  cell $s push push bc-push density-push-ens3 nominal tangent
done
