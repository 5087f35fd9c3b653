#!/usr/bin/env bash
# The BC's mixture head (`b2m train policy --action-modes K`, b2m's) against the paper's MSE head, on the same data,
# training seeds and evaluation episodes.
#   bash benchmarks/bc_modes.sh [results] [TAG] [DATA] [BC_SEEDS...]      (default: results amd-avx2 via 0)
# DATA: `paper` (the folder's data/pick-and-drop.hdf5, the tables') or `via` (data/pick-and-drop-via6cm.hdf5, which
# benchmarks/via_demos.sh collects). Per training seed it trains `bc-pick-and-drop[-via]-m<K>[-s<seed>]` with `b2m
# train policy`'s defaults and --action-modes MODES (default 5), then runs `bc_rows` (benchmarks/common.sh) on it:
# ROWS (default "bc paper debounced nominal-bc nominal-debounced") on EVAL_SEEDS (default "7 8 9", the seeds no
# choice saw), 100 episodes each, tagged TAG. The MSE heads' cells are via_demos.sh's (and the tables') on the
# same seeds, e.g. on the second model set:
#   bash benchmarks/bc_modes.sh results-seed1 seed1-models-amd-avx2 via 1
# BC_FLAGS adds `b2m train policy` flags, and RUN_SUFFIX names those runs, e.g.
#   BC_FLAGS="--xyz-weight 0.25" RUN_SUFFIX=-x0.25 ROWS="nominal-bc bc" bash benchmarks/bc_modes.sh results-seed1 seed1-models-amd-avx2 paper 1
# ACT_ON=mean evaluates a copy of each run, `<run>-mean`, that acts on the mixture's mean instead of its most probable
# mode (the same weights; `PolicyConfig.act_on`).
# Pool the outputs with `approach_side.py` or `failure_modes.py --pool` (docs/results.md, "A mixture head for the BC").
set -euo pipefail
R=${1:-results}; TAG=${2:-amd-avx2}; DATA_NAME=${3:-via}; shift 3 || shift $# || true
SEEDS=${*:-0}
export MUJOCO_GL=egl
MODES=${MODES:-5}; RUNS=$R/runs
case $DATA_NAME in
  paper) DATA=$R/data/pick-and-drop.hdf5; STEM=bc-pick-and-drop;;
  via) DATA=$R/data/pick-and-drop-via6cm.hdf5; STEM=bc-pick-and-drop-via;;
  *) echo "bc_modes.sh: DATA must be paper or via, got $DATA_NAME" >&2; exit 2;;
esac
[ -f $DATA ] || { echo "bc_modes.sh: $DATA is missing (via: run benchmarks/via_demos.sh first)" >&2; exit 2; }
source benchmarks/common.sh
ROWS=${ROWS:-bc paper debounced nominal-bc nominal-debounced}; EVAL_SEEDS=${EVAL_SEEDS:-7 8 9}
for b in $SEEDS; do
  bc=$STEM-m$MODES${RUN_SUFFIX:-}$([ $b = 0 ] || echo -s$b)
  [ -f $RUNS/$bc/model.safetensors ] || .venv/bin/b2m train policy --data $DATA --out $RUNS/$bc --seed $b \
      --action-modes $MODES ${BC_FLAGS:-} --overwrite 2>&1 | tr '\r' '\n' | grep -a "^policy:"
  if [ "${ACT_ON:-mode}" = mean ]; then  # the same weights, acting on the mixture's mean (PolicyConfig.act_on)
    [ -d $RUNS/$bc-mean ] || { cp -r $RUNS/$bc $RUNS/$bc-mean && .venv/bin/python -c "
import json, sys; from pathlib import Path; from b2m.models.checkpoint import write_json
p = Path(sys.argv[1]) / 'config.json'; c = json.loads(p.read_text()); c['model']['act_on'] = 'mean'; write_json(p, c)
" $RUNS/$bc-mean; }
    bc=$bc-mean
  fi
  bc_rows $R $TAG $bc
done
