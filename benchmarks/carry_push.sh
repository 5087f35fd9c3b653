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
# POLICY and DENSITY name other runs under <results>/runs (names end in -POLICY / -DENSITY); METHODS picks the
# rows (default "expert bc bcr-linear bcr-tangent bcr-persist3"):
#   MAGNITUDE=0.20 POLICY=bc-pick-and-drop-shift1 METHODS="bc bcr-linear" bash benchmarks/carry_push.sh results
#   MAGNITUDE=0.20 DENSITY=density-pick-and-drop-seed1 METHODS=bcr-linear bash benchmarks/carry_push.sh results-ensemble
# QUADRANT=2 pushes in theta ~ U[pi/2, pi) instead, away from the bin along x (names end in -q2).
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-0 1 2}
MAGNITUDE=${MAGNITUDE:-0.10}; TAG=; [ "$MAGNITUDE" = 0.10 ] || TAG=-m$MAGNITUDE
POLICY=${POLICY:-bc-pick-and-drop}; [ "$POLICY" = bc-pick-and-drop ] || TAG=$TAG-$POLICY
DENSITY=${DENSITY:-density-pick-and-drop}; [ "$DENSITY" = density-pick-and-drop ] || TAG=$TAG-$DENSITY
METHODS=${METHODS:-expert bc bcr-linear bcr-tangent bcr-persist3}
QUADRANT=${QUADRANT:-1}; THETA=()
[ "$QUADRANT" = 1 ] || { TAG=$TAG-q$QUADRANT; THETA=(--perturbation.theta-low 1.5707963267948966 --perturbation.theta-high 3.141592653589793); }
[ "$QUADRANT" = 1 ] || [ "$QUADRANT" = 2 ] || { echo "QUADRANT must be 1 or 2, got $QUADRANT" >&2; exit 2; }
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/carry-push; mkdir -p $OUT
source benchmarks/common.sh
PUSH=(--condition perturbed --perturbation.trigger grasp --perturbation.gripper hold --perturbation.start-step 5
      --perturbation.magnitude $MAGNITUDE "${THETA[@]}")
REC=(--policy $RUNS/$POLICY --encoder $RUNS/encoder --density $RUNS/$DENSITY)
declare -A FLAGS=([expert]="--expert" [bc]="--policy $RUNS/$POLICY" [bcr-linear]="${REC[*]}"
                  [bcr-tangent]="${REC[*]} --blend tangent" [bcr-persist3]="${REC[*]} --gate-persist 3")
for s in $SEEDS; do
  for label in $METHODS; do
    f=$OUT/s$s-$label$TAG.json
    $B eval --task pick-and-drop "${PUSH[@]}" --seed $s --out $f ${FLAGS[$label]} > /dev/null
    SHOW_LENGTH=1 show $f "seed $s $label$TAG:"
  done
done
args=()
for label in $METHODS; do
  args+=(--group "$label$TAG" $(for s in $SEEDS; do echo $OUT/s$s-$label$TAG.json; done))
done
.venv/bin/python benchmarks/pool_cells.py "${args[@]}"
