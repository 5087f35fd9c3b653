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
# TASK=push does the same for the push BC (its one cell, nominal, as in Table II): it trains
# <results>/runs/bc-push-seed<BC_SEED> and writes <results>/bc-seeds/push-bc<BC_SEED>-s<seed>-nominal-<method>.json.
# SHIFT=K trains the BC with `--shift-actions K` instead (K = 1: the tables' shifted-action BC, another seed) into
# <results>/runs/bc-<task>-shift<K>-seed<BC_SEED>; its JSONs are named shift<K>-bc<BC_SEED>-... (after push- for push).
set -euo pipefail
R=${1:-results}; BC_SEED=${2:-1}; shift 2 || true
SEEDS=${*:-0 1 2}
TASK=${TASK:-pick-and-drop}
case $TASK in
  pick-and-drop) CONDITIONS="nominal perturbed"; PREFIX=;;
  push) CONDITIONS=nominal; PREFIX=push-;;
  *) echo "bc_seed_cells.sh: unknown TASK $TASK; known: pick-and-drop push" >&2; exit 2;;
esac
SHIFT=${SHIFT:-0}
[[ $SHIFT =~ ^[0-9]+$ ]] || { echo "bc_seed_cells.sh: SHIFT must be a whole number of steps, got $SHIFT" >&2; exit 2; }
NAME=bc-$TASK; [ $SHIFT = 0 ] || { NAME=$NAME-shift$SHIFT; PREFIX=${PREFIX}shift$SHIFT-; }
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; POL=$RUNS/$NAME-seed$BC_SEED; OUT=$R/bc-seeds; mkdir -p $OUT
source benchmarks/common.sh
[ -f $POL/model.safetensors ] || $B train policy --data $R/data/$TASK.hdf5 --out $POL --seed $BC_SEED --shift-actions $SHIFT
REC="--encoder $RUNS/encoder --density $RUNS/density-$TASK"
declare -A FLAGS=([bc]="" [bcr-linear]="$REC" [bcr-tangent]="$REC --blend tangent" [bcr-persist3]="$REC --gate-persist 3"
                 [bcr-debounced]="$REC --blend tangent --gate-persist 3 --gate-release 3")
METHODS=${METHODS:-bc bcr-linear bcr-tangent bcr-persist3}
for m in $METHODS; do
  [ -n "${FLAGS[$m]+set}" ] || { echo "bc_seed_cells.sh: unknown method $m; known: ${!FLAGS[*]}" >&2; exit 2; }
done
for s in $SEEDS; do
  for c in $CONDITIONS; do
    for m in $METHODS; do
      f=$OUT/${PREFIX}bc$BC_SEED-s$s-$c-$m.json
      $B eval --task $TASK --condition $c --policy $POL ${FLAGS[$m]} --seed $s --out $f > /dev/null
      show $f "$NAME seed $BC_SEED, eval seed $s, $c $m:"
    done
  done
done
args=()
for c in $CONDITIONS; do
  for m in $METHODS; do
    args+=(--group "$NAME seed $BC_SEED $c $m" $(for s in $SEEDS; do echo $OUT/${PREFIX}bc$BC_SEED-s$s-$c-$m.json; done))
  done
done
.venv/bin/python benchmarks/pool_cells.py "${args[@]}"
