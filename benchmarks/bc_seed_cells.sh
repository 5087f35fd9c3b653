#!/usr/bin/env bash
# The pick-and-drop cells with another BC training seed, on the encoder and density of a `b2m reproduce` folder.
#   bash benchmarks/bc_seed_cells.sh [results] [BC_SEED] [EVAL_SEEDS...]     (default: results 1 0 1 2)
# Trains BC with `--seed BC_SEED` (the default recipe) into <results>/runs/bc-pick-and-drop-seed<BC_SEED> unless it
# is there, then evaluates it nominal and perturbed (the authors' protocol), 100 episodes per cell and evaluation
# seed: BC alone, BC+R with the paper's linear blend, with `--blend tangent` and with `--gate-persist 3`. JSONs in
# <results>/bc-seeds/; prints one line per cell, then every cell pooled over the evaluation seeds.
# METHODS picks the rows (default "bc bcr-linear bcr-tangent bcr-persist3"); bcr-debounced is the tables'
# `BC+R debounced` (--blend tangent --gate-persist 3 --gate-release 3), e.g. for a second model set:
#   METHODS="bc bcr-linear bcr-debounced" bash benchmarks/bc_seed_cells.sh results-seed1 0 7 8 9
set -euo pipefail
R=${1:-results}; BC_SEED=${2:-1}; shift 2 || true
SEEDS=${*:-0 1 2}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; POL=$RUNS/bc-pick-and-drop-seed$BC_SEED; OUT=$R/bc-seeds; mkdir -p $OUT
source benchmarks/common.sh
[ -f $POL/model.safetensors ] || $B train policy --data $R/data/pick-and-drop.hdf5 --out $POL --seed $BC_SEED
REC="--encoder $RUNS/encoder --density $RUNS/density-pick-and-drop"
declare -A FLAGS=([bc]="" [bcr-linear]="$REC" [bcr-tangent]="$REC --blend tangent" [bcr-persist3]="$REC --gate-persist 3"
                 [bcr-debounced]="$REC --blend tangent --gate-persist 3 --gate-release 3")
METHODS=${METHODS:-bc bcr-linear bcr-tangent bcr-persist3}
for m in $METHODS; do
  [ -n "${FLAGS[$m]+set}" ] || { echo "bc_seed_cells.sh: unknown method $m; known: ${!FLAGS[*]}" >&2; exit 2; }
done
for s in $SEEDS; do
  for c in nominal perturbed; do
    for m in $METHODS; do
      f=$OUT/bc$BC_SEED-s$s-$c-$m.json
      $B eval --task pick-and-drop --condition $c --policy $POL ${FLAGS[$m]} --seed $s --out $f > /dev/null
      show $f "BC seed $BC_SEED, eval seed $s, $c $m:"
    done
  done
done
args=()
for c in nominal perturbed; do
  for m in $METHODS; do
    args+=(--group "BC seed $BC_SEED $c $m" $(for s in $SEEDS; do echo $OUT/bc$BC_SEED-s$s-$c-$m.json; done))
  done
done
.venv/bin/python benchmarks/pool_cells.py "${args[@]}"
