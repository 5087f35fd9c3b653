#!/usr/bin/env bash
# Demonstrations that come in to the cylinder from every side (`b2m collect demos --via-radius`), against the
# paper's, which come straight in from home.
#   bash benchmarks/via_demos.sh [results] [TAG] [BC_SEEDS...]      (default: results amd-avx2 0 1)
# On a `b2m reproduce` folder: collects 120 pick-and-drop demonstrations with the folder's own collection seed
# (DATA_SEED, below) and a 6 cm via point at a uniform bearing, trains a BC on them per training seed with `b2m train
# policy`'s defaults (the tables' BC settings), and, for the via-density row, a density on them with the folder's
# encoder. Then, per BC, `failure_modes.py` rows on the
# tables' evaluation seeds 0-2, 100 episodes each: after the authors' push, BC alone, the paper's method and
# `BC+R debounced` (tangent blend, persist 3, release 3), both with the folder's density (straight demonstrations) and
# the debounced one with the via density; after the other quadrant's push, BC alone and debounced; at nominal, BC
# alone and debounced.
# EVAL_SEEDS (default "0 1 2") picks the evaluation seeds; ROWS (default all: "bc paper debounced via-density q2-bc
# q2-debounced nominal-bc nominal-debounced") the rows; DATA_SEED (default 0) the demonstrations' collection seed, e.g.
# on the seeds no choice saw, and on the second model set with its own seed:
#   EVAL_SEEDS="7 8 9" ROWS="bc paper debounced nominal-bc nominal-debounced" bash benchmarks/via_demos.sh results amd-avx2 0 1 2
#   DATA_SEED=1 EVAL_SEEDS="7 8 9" ROWS="bc paper debounced nominal-bc nominal-debounced" \
#       bash benchmarks/via_demos.sh results-seed1 seed1-models-amd-avx2 1 0 2
# Pool and split the outputs with `approach_side.py` (docs/results.md, "Beyond the paper: demonstrations that come in
# from every side").
set -euo pipefail
R=${1:-results}; TAG=${2:-amd-avx2}; shift 2 || shift $# || true
SEEDS=${*:-0 1}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; DATA=$R/data/pick-and-drop-via6cm.hdf5
source benchmarks/common.sh
DATA_SEED=${DATA_SEED:-0}  # the folder's own collection seed: `b2m reproduce --seed 1` collected with 1
ALL_ROWS="bc paper debounced via-density q2-bc q2-debounced nominal-bc nominal-debounced"
ROWS=${ROWS:-$ALL_ROWS}
[ -f $DATA ] || $B collect demos --task pick-and-drop --via-radius 0.06 --seed $DATA_SEED --out $DATA 2>&1 \
    | tr '\r' '\n' | grep -a "^wrote"
[[ " $ROWS " != *" via-density "* ]] || train_density $DATA $RUNS/encoder $RUNS/density-pick-and-drop-via --seed $DATA_SEED
for b in $SEEDS; do
  bc=bc-pick-and-drop-via$([ $b = 0 ] || echo -s$b)
  [ -f $RUNS/$bc/model.safetensors ] || $B train policy --data $DATA --out $RUNS/$bc --seed $b --overwrite \
      2>&1 | tr '\r' '\n' | grep -a "^policy:"
  bc_rows $R $TAG-via $bc
done
