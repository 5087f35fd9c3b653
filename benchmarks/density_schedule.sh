#!/usr/bin/env bash
# Does a longer density schedule make the MDN learn to read o_0 on every seed?
#   STEPS=8000 bash benchmarks/density_schedule.sh [results] [SEEDS...]
# For each density training seed (default 1), trains the pick-and-drop density of a `b2m reproduce` folder with
# --steps $STEPS (otherwise the defaults) into <results>/density-long/density-pick-and-drop-seedS-sSTEPS, and the
# default 4000-step one into .../density-pick-and-drop-seedS-s4000 unless that exists, then prints each one's best
# valid NLL and evaluates BC+R (the paper's linear blend, the folder's encoder and BC) nominal and perturbed on
# evaluation seed 1 (disjoint from the tables'), 100 episodes per cell.
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-1}
STEPS=${STEPS:-8000}
export MUJOCO_GL=egl
source benchmarks/common.sh
B=.venv/bin/b2m; OUT=$R/density-long; mkdir -p $OUT
for s in $SEEDS; do
  for n in 4000 $STEPS; do
    d=$OUT/density-pick-and-drop-seed$s-s$n
    train_density $R/data/pick-and-drop.hdf5 $R/runs/encoder $d --seed $s --steps $n
    .venv/bin/python -c "import json,sys; m=json.load(open(sys.argv[1])); print(sys.argv[2], 'best valid NLL', round(m['best_valid'], 3), 'at step', m['best_step'])" $d/metrics.json "density seed $s, $n steps:"
    for c in nominal perturbed; do
      f=$OUT/s1-$c-seed$s-s$n.json
      [ -f $f ] || $B eval --task pick-and-drop --condition $c --policy $R/runs/bc-pick-and-drop --encoder $R/runs/encoder \
          --density $d --seed 1 --out $f > /dev/null
      show $f "seed 1 $c BC+R linear, density seed $s, $n steps:"
    done
  done
done
