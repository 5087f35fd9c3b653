#!/usr/bin/env bash
# Selection sweeps on evaluation seeds disjoint from the tables' (--seed 1; the tables use seed 0),
# on the runs of a `b2m reproduce` folder, 100 episodes per cell. Prints grasp and drop counts.
#   bash benchmarks/sweep_disjoint_seeds.sh [results] [release|tau]
# release: BC's release threshold (BC alone nominal, plus BC+R for the unshifted BC).
# tau:     the gate temperature on pick-and-drop (nominal, perturbed) and push.
set -euo pipefail
R=${1:-results}; WHAT=${2:-release}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/sweeps; mkdir -p $OUT
source benchmarks/common.sh
ev() {  # ev NAME TASK CONDITION ARGS...
  local name=$1 task=$2 c=$3; shift 3
  $B eval --task $task --condition $c --episodes 100 --seed 1 --out $OUT/$name.json "$@" > /dev/null
  show $OUT/$name.json "$name"
}
BCR="--encoder $RUNS/encoder --density $RUNS/density-pick-and-drop --blend linear"  # the paper's blend, as measured
if [ "$WHAT" = release ]; then
  for t in 0.43 0.52 0.6 0.7; do
    ev release-$t-bc pick-and-drop nominal --policy $RUNS/bc-pick-and-drop --release-threshold $t
    ev release-$t-bcr pick-and-drop nominal --policy $RUNS/bc-pick-and-drop --release-threshold $t $BCR
  done
  for t in 0.11 0.2 0.3 0.485 0.6 0.7 0.75 0.85; do
    ev release-$t-shift1 pick-and-drop nominal --policy $RUNS/bc-pick-and-drop-shift1 --release-threshold $t
  done
else
  ev push-bc push nominal --policy $RUNS/bc-push
  for t in 0.5 1.0 2.0; do
    for c in nominal perturbed; do ev tau-$t-$c pick-and-drop $c --policy $RUNS/bc-pick-and-drop --tau $t $BCR; done
    ev tau-$t-push push nominal --policy $RUNS/bc-push --tau $t --encoder $RUNS/encoder --density $RUNS/density-push --blend linear
  done
fi
