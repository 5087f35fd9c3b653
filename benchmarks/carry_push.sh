#!/usr/bin/env bash
# A push with the object in hand (b2m's condition, beyond the paper's protocol).
#   bash benchmarks/carry_push.sh [results] [SEEDS...]
# The authors' push (10 cm over 35 steps in a direction theta ~ U[0, pi/2), then 9 still steps), but begun
# 5 steps after the cylinder is first held (by then it is ~10 cm off the table) and with the gripper kept
# closed, so the arm is displaced mid-carry: `--perturbation.trigger grasp --perturbation.gripper hold
# --perturbation.start-step 5`. Pick-and-drop, the task's 100-step limit, 100 episodes per cell, on the runs
# of a `b2m reproduce` folder: BC alone, BC+R with the paper's linear blend, with `--blend tangent` and with
# `--gate-persist 3`, and the scripted demonstrator. Evaluation seeds default to 0 1 2. Eval JSONs land in
# <results>/carry-push/; prints one line per cell, then the cells pooled over the seeds.
# MAGNITUDE=M pushes M metres instead of the authors' 0.10 (names end in -mM):
#   MAGNITUDE=0.20 bash benchmarks/carry_push.sh results 0 1 2
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-0 1 2}
MAGNITUDE=${MAGNITUDE:-0.10}; TAG=; [ "$MAGNITUDE" = 0.10 ] || TAG=-m$MAGNITUDE
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/carry-push; mkdir -p $OUT
source benchmarks/common.sh
PUSH=(--condition perturbed --perturbation.trigger grasp --perturbation.gripper hold --perturbation.start-step 5
      --perturbation.magnitude $MAGNITUDE)
REC=(--encoder $RUNS/encoder --density $RUNS/density-pick-and-drop)
for s in $SEEDS; do
  run() {  # label, flags...
    local label=$1; shift
    $B eval --task pick-and-drop "${PUSH[@]}" --seed $s --out $OUT/s$s-$label$TAG.json "$@" > /dev/null
    SHOW_LENGTH=1 show $OUT/s$s-$label$TAG.json "seed $s $label$TAG:"
  }
  run expert --expert
  run bc --policy $RUNS/bc-pick-and-drop
  run bcr-linear --policy $RUNS/bc-pick-and-drop "${REC[@]}"
  run bcr-tangent --policy $RUNS/bc-pick-and-drop "${REC[@]}" --blend tangent
  run bcr-persist3 --policy $RUNS/bc-pick-and-drop "${REC[@]}" --gate-persist 3
done
args=()
for label in expert bc bcr-linear bcr-tangent bcr-persist3; do
  args+=(--group "$label$TAG" $(for s in $SEEDS; do echo $OUT/s$s-$label$TAG.json; done))
done
.venv/bin/python benchmarks/pool_cells.py "${args[@]}"
