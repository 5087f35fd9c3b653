#!/usr/bin/env bash
# The gate's eps without the held-out episode that holds the most steps below it, in closed loop, beside the cells
# evaluated with eps as calibrated (docs/results.md, "Where eps comes from").
#   bash benchmarks/eps_trim_cells.sh [SEEDS...]
# eps is each density's `eps_log_without_top1_episode` in EPS_TAIL (default benchmarks/results/eps-tail-amd-avx2.json,
# written by `python benchmarks/eps_tail.py --runs results/runs/density-* results-seed1/runs/density-*`), passed as
# `--eps` (`b2m calibrate density RUN --trim-episodes 1` computes it into the run itself, equal to 1e-6). On evaluation
# seeds 7 8 9 (default), 100 episodes each, `BC+R debounced` (--blend tangent --gate-persist 3 --gate-release 3)
# unless a name says the paper's method; JSONs in <results>/eps-tail/, existing ones kept:
# - results-seed1 (the `b2m reproduce --seed 1` models): its pick-and-drop BC behind its encoder's densities of
#   seeds 0 and 2 (16 units) and 1 (64 units), perturbed and nominal, and the paper's method perturbed; compare with
#   results-seed1/density-hidden/ (benchmarks/density_hidden.sh).
# - results: its shipped densities in the five cells (pick-and-drop nominal and perturbed behind both BCs, push
#   nominal, and the paper's method on push); compare with results/blend/ (benchmarks/held_out_seeds.sh). Then its
#   other pick-and-drop densities (seeds 1-4 with 16 units, 0-4 with 64) behind the pick-and-drop BC, perturbed and
#   nominal; compare with results/density-hidden/.
set -euo pipefail
SEEDS=${*:-7 8 9}
EPS_TAIL=${EPS_TAIL:-benchmarks/results/eps-tail-amd-avx2.json}
export MUJOCO_GL=egl
B=.venv/bin/b2m
DEBOUNCED=(--blend tangent --gate-persist 3 --gate-release 3)
source benchmarks/common.sh

eps_of() {  # eps_of DENSITY_RUN: that run's eps without its top episode
  .venv/bin/python -c "import json, sys; r = json.load(open(sys.argv[1]))['runs']; \
print([x for x in r if x['run'] == sys.argv[2]][0]['eps_log_without_top1_episode'])" "$EPS_TAIL" "$1"
}
cell() {  # cell OUT_JSON RESULTS TASK POLICY DENSITY CONDITION SEED [FLAGS...]
  local f=$1 r=$2 task=$3 pol=$4 den=$5 cond=$6 s=$7; shift 7
  [ -f $f ] || $B eval --task $task --policy $r/runs/$pol --encoder $r/runs/encoder --density $r/runs/$den \
      --condition $cond --episodes 100 --seed $s --eps $(eps_of $r/runs/$den) "$@" --out $f > /dev/null
  show $f $(basename $f .json)
}

density_cells() {  # density_cells RESULTS DENSITY_SUFFIX...: its pick-and-drop BC behind each, perturbed and nominal
  local r=$1; shift
  for c in perturbed nominal; do
    for d in "$@"; do
      for s in $SEEDS; do
        cell $r/eps-tail/s$s-bc-pick-and-drop-$c-$d-tangent-p3-r3-eps-without-top1.json $r pick-and-drop \
            bc-pick-and-drop density-pick-and-drop-$d $c $s "${DEBOUNCED[@]}"
      done
    done
  done
}

R=results-seed1; OUT=$R/eps-tail; mkdir -p $OUT
density_cells $R d0-h16 d1-h64 d2-h16
for d in d0-h16 d1-h64 d2-h16; do
  for s in $SEEDS; do
    cell $OUT/s$s-bc-pick-and-drop-perturbed-$d-eps-without-top1.json $R pick-and-drop bc-pick-and-drop \
        density-pick-and-drop-$d perturbed $s
  done
done

R=results; OUT=$R/eps-tail; mkdir -p $OUT
for s in $SEEDS; do
  cell $OUT/s$s-push-tangent-p3-r3-eps-without-top1.json $R push bc-push density-push nominal $s "${DEBOUNCED[@]}"
  cell $OUT/s$s-push-linear-eps-without-top1.json $R push bc-push density-push nominal $s
done
for s in $SEEDS; do
  for c in perturbed nominal; do
    cell $OUT/s$s-$c-tangent-p3-r3-eps-without-top1.json $R pick-and-drop bc-pick-and-drop density-pick-and-drop \
        $c $s "${DEBOUNCED[@]}"
    cell $OUT/s$s-shifted-$c-tangent-p3-r3-eps-without-top1.json $R pick-and-drop bc-pick-and-drop-shift1 \
        density-pick-and-drop $c $s "${DEBOUNCED[@]}"
  done
done
density_cells $R d1-h16 d2-h16 d3-h16 d4-h16 d0-h64 d1-h64 d2-h64 d3-h64 d4-h64
