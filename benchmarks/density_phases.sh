#!/usr/bin/env bash
# A density that knows the gripper's phase (`b2m train density --phases 3`) against the paper's
# open/closed density (`--phases 2`, the default), in the pick-and-drop BC+R cells.
#   bash benchmarks/density_phases.sh [results] [SEEDS...]
# Trains <results>/runs/density-pick-and-drop-phases3 (the default density's settings, on the same
# encoder and data; skipped when it exists), then runs `b2m eval` of BC+R with each density for each
# evaluation seed (default: 0, the tables', and 1): nominal and perturbed, with the BC and the
# shifted-action BC; 100 episodes each, cached by file. Eval JSONs land in <results>/phases/.
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-0 1}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/phases; mkdir -p $OUT
source benchmarks/common.sh
P3=$RUNS/density-pick-and-drop-phases3
if [ ! -f $P3/model.safetensors ]; then
  $B train density --data $R/data/pick-and-drop.hdf5 --encoder $RUNS/encoder --out $P3 --phases 3 --overwrite \
    2>&1 | tr '\r' '\n' | grep -a "^density:"
fi
cell() {  # seed, label, policy, density, condition
  local s=$1 label=$2 pol=$3 den=$4 c=$5 f=$OUT/s$1-$2-$4-$5.json
  [ -f $f ] || $B eval --task pick-and-drop --condition $c --policy $RUNS/$pol --encoder $RUNS/encoder \
      --density $RUNS/$den --seed $s --out $f > /dev/null
  show $f "seed $s $label $den $c:"
}
for s in $SEEDS; do
  for den in density-pick-and-drop density-pick-and-drop-phases3; do
    for c in nominal perturbed; do
      cell $s bc bc-pick-and-drop $den $c
      cell $s shifted bc-pick-and-drop-shift1 $den $c
    done
  done
done
