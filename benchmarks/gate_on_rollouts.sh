#!/usr/bin/env bash
# The gate's eps calibrated on BC's own successful nominal rollouts instead of held-out demonstrations.
#   bash benchmarks/gate_on_rollouts.sh [results] [ENCODER_DIR] [DENSITY_DIR] [SEEDS...]
# The question: does the default eps (the 5% quantile of held-out demonstration log rho) put BC's own
# successful states under the gate, where an eps from those states would not? This script:
# 1. runs BC alone (no recovery) for 100 nominal pick-and-drop episodes on rollout seed 100 (disjoint from the
#    evaluation seeds) and keeps the successful ones (`b2m collect rollouts --condition nominal`);
# 2. scores every step of them with the encoder and density (`b2m score`) and takes eps = the 5% quantile of
#    their log rho;
# 3. evaluates BC+R (linear blend) with that eps, nominal and perturbed, on each evaluation seed (default 1,
#    disjoint from the tables' 0), 100 episodes each.
# ENCODER_DIR and DENSITY_DIR default to <results>/runs/encoder and <results>/runs/density-pick-and-drop; outputs
# go to <results>/gate-rollouts/<density name>/.
set -euo pipefail
R=${1:-results}; ENC=${2:-$R/runs/encoder}; DEN=${3:-$R/runs/density-pick-and-drop}; shift 3 || shift $#
SEEDS=${*:-1}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/gate-rollouts/$(basename $(dirname $DEN))-$(basename $DEN); mkdir -p $OUT
source benchmarks/common.sh
ROLL=$R/gate-rollouts/bc-nominal-rollouts.hdf5  # BC alone: the same file for every encoder and density
[ -f $ROLL ] || $B collect rollouts --policy $RUNS/bc-pick-and-drop --condition nominal --episodes 100 --seed 100 \
    --out $ROLL > /dev/null 2>&1
[ -f $OUT/score/scores.json ] || $B score --data $ROLL --encoder $ENC --density $DEN --out $OUT/score > /dev/null 2>&1
EPS=$(.venv/bin/python -c "
import json, sys
import numpy as np
d = json.load(open(sys.argv[1]))
lr = np.concatenate([e['log_rho'] for e in d['per_episode']])
print(float(np.quantile(lr, 0.05)))" $OUT/score/scores.json)
.venv/bin/python -c "import json,sys; c=json.load(open(sys.argv[1]))['calibration']; print(f'eps: demonstrations {c[\"eps_log\"]:.3f}, BC rollouts {float(sys.argv[2]):.3f}')" $DEN/config.json $EPS
for s in $SEEDS; do
  for c in nominal perturbed; do
    f=$OUT/s$s-$c.json
    [ -f $f ] || $B eval --task pick-and-drop --condition $c --policy $RUNS/bc-pick-and-drop --encoder $ENC --density $DEN \
        --eps $EPS --seed $s --out $f > /dev/null 2>&1
    SHOW_LENGTH=1 show $f "seed $s $c BC+R, eps from BC's rollouts:"
  done
done
