#!/usr/bin/env bash
# BC training-seed variance on a `b2m reproduce` folder: BC (seed S) alone and with the reproduction's
# encoder and density, nominal and perturbed, 100 episodes each. The reproduction itself is seed 0.
#   bash benchmarks/bc_seed_variance.sh [results] [seeds...]
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-1 2}
export MUJOCO_GL=egl
B=.venv/bin/b2m
for s in $SEEDS; do
  $B train policy --data $R/data/pick-and-drop.hdf5 --out $R/seeds/bc-s$s --seed $s --overwrite
  for c in nominal perturbed; do
    $B eval --task pick-and-drop --policy $R/seeds/bc-s$s --condition $c --episodes 100 --out $R/seeds/eval-bc-$c-s$s.json
    $B eval --task pick-and-drop --policy $R/seeds/bc-s$s --encoder $R/runs/encoder --density $R/runs/density-pick-and-drop \
      --condition $c --episodes 100 --out $R/seeds/eval-bcr-$c-s$s.json
  done
done
