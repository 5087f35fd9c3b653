#!/usr/bin/env bash
# BC retrained on BC+recovery's own successful perturbed rollouts (`b2m collect rollouts`), against the original BC
# and against a BC given as many extra demonstrator episodes instead.
#   [TASK=push COLLECT=nominal EXTRA_PUSHES=0 TANGENT=1 SHIFT=1 CAP=70] bash benchmarks/selftrain.sh [results] [ROUNDS] [SEEDS...]
# Round k collects 400 rollouts (COLLECT: perturbed by default) of the current BC with recovery (rollout seed
# 99 + k, disjoint from the evaluation seeds), appends the successful ones to the current training set, and trains
# a new BC with the BC settings its README results were measured with (the previous default: 2500 steps in
# fp32, training seed 0). Each round's control trains the same
# BC on as many episodes of the demonstrator (its first 120 + the rollouts kept so far). Every BC, the original
# included, is evaluated alone and with recovery (the reproduction's encoder and density, unchanged): nominal and
# perturbed on each evaluation seed (default: 0, the tables', and 1), and, on seed 0, under two pushes it never
# trained on (directions in [pi/2, pi) and a 15 cm push; EXTRA_PUSHES=0 leaves them out). TANGENT=1 adds BC+R
# with `--blend tangent` in the nominal and perturbed cells. TASK defaults to pick-and-drop. 100 episodes per
# cell. CAP=n keeps at most n new rollouts in rounds 2 and up (their files and labels get a -cap<n> suffix, so
# round 1 is shared with the uncapped runs). SHIFT=1 starts from the shifted-action BC and trains every BC with `--shift-actions 1`. Everything lands
# in <results>/selftrain/ (other tasks: <results>/selftrain-<task>/, with SHIFT: a -shift<k> suffix); one line per
# cell.
set -euo pipefail
R=${1:-results}; ROUNDS=${2:-1}; shift 2 || shift $# || true
SEEDS=${*:-0 1}
export MUJOCO_GL=egl
TASK=${TASK:-pick-and-drop}; COLLECT=${COLLECT:-perturbed}; EXTRA_PUSHES=${EXTRA_PUSHES:-1}; TANGENT=${TANGENT:-0}
CAP=${CAP:-}; SHIFT=${SHIFT:-0}; BASE=bc-$TASK; [ $SHIFT = 0 ] || BASE=bc-$TASK-shift$SHIFT
OUT=$R/selftrain; [ $TASK = pick-and-drop ] || OUT=$R/selftrain-$TASK; [ $SHIFT = 0 ] || OUT=$OUT-shift$SHIFT
B=.venv/bin/b2m; RUNS=$R/runs; mkdir -p $OUT/data $OUT/runs $OUT/evals
source benchmarks/common.sh
DEN="--encoder $RUNS/encoder --density $RUNS/density-$TASK"
both() {  # label, policy, seed, condition tag, eval flags... (a cell whose JSON exists is shown, not rerun)
  local label=$1 pol=$2 s=$3 tag=$4; shift 4
  local o=$OUT/evals/s$s-$label-$tag
  [ -f $o-bc.json ] || $B eval --task $TASK --policy $pol --seed $s "$@" --out $o-bc.json > /dev/null
  show $o-bc.json "seed $s $label $tag BC:"
  [ -f $o-bcr.json ] || $B eval --task $TASK --policy $pol $DEN --blend linear --seed $s "$@" --out $o-bcr.json > /dev/null
  show $o-bcr.json "seed $s $label $tag BC+R:"
  if [ $TANGENT = 1 ] && [[ $tag = nominal || $tag = perturbed ]]; then
    [ -f $o-bcr-tangent.json ] || $B eval --task $TASK --policy $pol $DEN --blend tangent --seed $s "$@" \
      --out $o-bcr-tangent.json > /dev/null
    show $o-bcr-tangent.json "seed $s $label $tag BC+R tangent:"
  fi
}
evaluate() {  # label, policy run
  for s in $SEEDS; do
    both $1 $2 $s nominal --condition nominal
    both $1 $2 $s perturbed --condition perturbed
  done
  [ $EXTRA_PUSHES = 1 ] || return 0
  both $1 $2 0 perturbed-theta90-180 --condition perturbed --perturbation.theta-low 1.5707963267948966 \
    --perturbation.theta-high 3.141592653589793
  both $1 $2 0 perturbed-15cm --condition perturbed --perturbation.magnitude 0.15
}
train() {  # data, run folder
  if [ ! -f $2/.selftrain-done ]; then  # a finished run, not one cut off after its first checkpoint
    $B train policy --data $1 --out $2 --steps 2500 --precision fp32 --shift-actions $SHIFT --overwrite && touch $2/.selftrain-done
  fi
}
control() {  # the control for a training set: as many episodes, all from the demonstrator (nominal, no pushes)
  local n
  n=$(.venv/bin/python -c "from b2m.data import open_dataset; print(len(open_dataset('$1').episodes))")
  [ -f $OUT/data/$TASK-demos$n.hdf5 ] || \
    $B collect demos --task $TASK --episodes $n --seed 0 --out $OUT/data/$TASK-demos$n.hdf5
  train $OUT/data/$TASK-demos$n.hdf5 $OUT/runs/bc-demos$n
  evaluate demos$n $OUT/runs/bc-demos$n
}
policy=$RUNS/$BASE; data=$R/data/$TASK.hdf5
evaluate round0 $policy
for k in $(seq 1 $ROUNDS); do
  name=round$k; cap=()
  if [ -n "$CAP" ] && [ $k -ge 2 ]; then name=round$k-cap$CAP; cap=(--max-kept $CAP); fi
  next=$OUT/data/$TASK+$name.hdf5
  [ -f $next ] || $B collect rollouts --task $TASK --condition $COLLECT --policy $policy $DEN --blend linear --demos $data \
    --episodes 400 --seed $((99 + k)) "${cap[@]}" --out $next
  data=$next; policy=$OUT/runs/bc-$name
  train $data $policy
  evaluate $name $policy
  control $data
done
