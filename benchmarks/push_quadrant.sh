#!/usr/bin/env bash
# The authors' perturbed cell with the push in the other quadrant: theta ~ U[pi/2, pi) instead of U[0, pi/2).
#   bash benchmarks/push_quadrant.sh [results] [SEEDS...]      (default: results 0 1 2)
# Pick-and-drop, the authors' push otherwise (10 cm over 35 steps at the start, gripper open, 9 still steps), the
# task's 100-step limit, 100 episodes per cell, on the runs of a `b2m reproduce` folder: BC alone and BC+R with the
# paper's linear blend. Eval JSONs land in <results>/push-q2/; prints one line per cell, then both pooled.
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-0 1 2}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/push-q2; mkdir -p $OUT
source benchmarks/common.sh
Q2=(--condition perturbed --perturbation.theta-low 1.5707963267948966 --perturbation.theta-high 3.141592653589793)
for s in $SEEDS; do
  $B eval --task pick-and-drop "${Q2[@]}" --policy $RUNS/bc-pick-and-drop --seed $s --out $OUT/s$s-bc.json > /dev/null
  show $OUT/s$s-bc.json "seed $s BC:"
  $B eval --task pick-and-drop "${Q2[@]}" --policy $RUNS/bc-pick-and-drop --encoder $RUNS/encoder \
     --density $RUNS/density-pick-and-drop --seed $s --out $OUT/s$s-bcr-linear.json > /dev/null
  show $OUT/s$s-bcr-linear.json "seed $s BC+R:"
done
.venv/bin/python benchmarks/pool_cells.py --group "BC" $(for s in $SEEDS; do echo $OUT/s$s-bc.json; done) \
  --group "BC+R linear" $(for s in $SEEDS; do echo $OUT/s$s-bcr-linear.json; done)
