#!/usr/bin/env bash
# Every cell of the tables on one more evaluation seed: BC alone, the tables' BC+R (one density,
# linear blend) and b2m's best (the 3-seed density ensemble of density_variants.sh, tangent blend).
#   bash benchmarks/seed_cells.sh [results] [SEED]     (default: results 2)
# Needs <results>/runs/density-<task>-ens3 (bash benchmarks/density_variants.sh builds them).
# 100 episodes per cell, cached by file; JSONs in <results>/cells-seed<SEED>/.
set -euo pipefail
R=${1:-results}; SEED=${2:-2}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/cells-seed$SEED; mkdir -p $OUT
source benchmarks/common.sh
cell() {  # name task policy condition [density blend]
  local f=$OUT/$1.json extra=()
  [ $# -gt 4 ] && extra=(--encoder $RUNS/encoder --density $RUNS/$5 --blend $6)
  [ -f $f ] || $B eval --task $2 --condition $4 --policy $RUNS/$3 "${extra[@]}" --seed $SEED --out $f > /dev/null
  show $f "seed $SEED $1:"
}
for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
  for c in nominal perturbed; do
    cell $pol-$c-bc pick-and-drop $pol $c
    cell $pol-$c-bcr pick-and-drop $pol $c density-pick-and-drop linear
    cell $pol-$c-ens-tangent pick-and-drop $pol $c density-pick-and-drop-ens3 tangent
  done
done
cell push-bc push bc-push nominal
cell push-bcr push bc-push nominal density-push linear
cell push-ens-tangent push bc-push nominal density-push-ens3 tangent
