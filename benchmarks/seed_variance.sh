#!/usr/bin/env bash
# Training-seed variance on a `b2m reproduce` folder, pick-and-drop, nominal and perturbed, 100 episodes each.
#   bash benchmarks/seed_variance.sh [results] [bc|density] [seeds...]
# bc:      BC retrained with seed S, alone and with the reproduction's encoder and density.
# density: the density retrained with seed S, with the reproduction's BC and encoder.
# The reproduction itself is seed 0. Outputs: <results>/seeds/.
set -euo pipefail
R=${1:-results}; WHAT=${2:-bc}; shift 2 || true
SEEDS=${*:-1 2}
export MUJOCO_GL=egl
B=.venv/bin/b2m
mkdir -p $R/seeds
ev() {  # ev NAME CONDITION ARGS...
  local name=$1 c=$2; shift 2
  $B eval --task pick-and-drop --condition $c --episodes 100 --out $R/seeds/eval-$name-$c.json "$@"
}
for s in $SEEDS; do
  if [ "$WHAT" = bc ]; then
    $B train policy --data $R/data/pick-and-drop.hdf5 --out $R/seeds/bc-s$s --seed $s --overwrite
    for c in nominal perturbed; do
      ev bc-s$s $c --policy $R/seeds/bc-s$s
      ev bcr-bc-s$s $c --policy $R/seeds/bc-s$s --encoder $R/runs/encoder --density $R/runs/density-pick-and-drop --blend linear
    done
  else
    $B train density --hidden ${DENSITY_HIDDEN:-16} --data $R/data/pick-and-drop.hdf5 --encoder $R/runs/encoder --out $R/seeds/density-s$s \
      --seed $s --overwrite
    for c in nominal perturbed; do
      ev bcr-density-s$s $c --policy $R/runs/bc-pick-and-drop --encoder $R/runs/encoder --density $R/seeds/density-s$s --blend linear
    done
  fi
done
