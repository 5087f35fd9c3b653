#!/usr/bin/env bash
# The perturbed cells again with a longer time limit: is what a long gate release costs the shifted-action BC the clock?
#   bash benchmarks/time_limit.sh [results] [LIMIT] [SEEDS...]          (defaults: results 120 0 1 2)
# Why: the perturbed protocol spends 44 of pick-and-drop's 100 steps on the push and the pause. At nominal the
# shifted-action BC needs 49 steps (median) to drop, the tables' BC 40 (benchmarks/time_budget.py), so a gate
# that keeps recovery in charge longer (`--gate-release 5` or 8) leaves the shifted BC no time to finish. If the
# clock is the reason, the loss should shrink when the episode has more time. This is an ablation only: the
# tables keep the task's limit. Evaluates, on a `b2m reproduce` folder's models, both pick-and-drop BCs under
# `perturbed` with `--max-episode-steps LIMIT`: BC alone and `BC+R debounced`'s tangent blend and persist 3 with
# release 3, 5 and 8 (RELEASES="..."); 100 episodes each, JSONs in <results>/time-limit/. Read them with
#   python benchmarks/time_budget.py --results results --seeds 0 1 2 --rows bc time-limit-t120 \
#       tangent-persist3-release3 time-limit-t120-tangent-p3-r3 ... --out ...
set -euo pipefail
R=${1:-results}; LIMIT=${2:-120}; shift 2 || shift $#
SEEDS=${*:-0 1 2}
RELEASES=${RELEASES:-3 5 8}
for f in $R/runs/bc-pick-and-drop $R/runs/bc-pick-and-drop-shift1 $R/runs/encoder $R/runs/density-pick-and-drop; do
  [ -f $f/model.safetensors ] || { echo "time_limit.sh: $f has no model.safetensors; run b2m reproduce first" >&2; exit 2; }
done
export MUJOCO_GL=egl
B=.venv/bin/b2m; OUT=$R/time-limit; mkdir -p $OUT
source benchmarks/common.sh
for s in $SEEDS; do
  for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
    f=$OUT/s$s-$pol-perturbed-t$LIMIT.json
    [ -f $f ] || $B eval --task pick-and-drop --condition perturbed --policy $R/runs/$pol --max-episode-steps $LIMIT \
        --seed $s --out $f > /dev/null
    show $f "seed $s $pol perturbed, limit $LIMIT, BC:"
    for r in $RELEASES; do
      f=$OUT/s$s-$pol-perturbed-t$LIMIT-tangent-p3-r$r.json
      [ -f $f ] || $B eval --task pick-and-drop --condition perturbed --policy $R/runs/$pol --encoder $R/runs/encoder \
          --density $R/runs/density-pick-and-drop --blend tangent --gate-persist 3 --gate-release $r \
          --max-episode-steps $LIMIT --seed $s --out $f > /dev/null
      show $f "seed $s $pol perturbed, limit $LIMIT, BC+R tangent persist 3 release $r:"
    done
  done
done
echo DONE
