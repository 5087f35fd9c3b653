#!/usr/bin/env bash
# A narrower encoder (`b2m train encoder --channels C`, 32 by default) against the paper's 64 channels:
# what it saves in training time and act() latency, and what it costs in accuracy and rescue.
#   bash benchmarks/encoder_width.sh [results] [C]
# On the data and BC runs of a `b2m reproduce` folder:
# 1. trains the encoder with C channels as the paper preset trains its own (3000 steps, fp32, seed 0) and
#    its densities for both tasks (<results>/width-cC/; runs that exist are reused);
# 2. measures the method's figures with benchmarks/bench_method.py (encoder accuracy, AUROC, recovery alone,
#    act() latency: benchmarks/results/width-cC-<task>.json);
# 3. evaluates BC+R, the paper's blend and b2m's tangent one, in every BC+R cell of the tables on evaluation
#    seeds 0, 1 and 2 (100 episodes each, cached by file), and pools them over the seeds beside the 64-channel
#    encoder's cells (<results>/evals for seed 0, <results>/blend from benchmarks/blend_variants.sh for 1 and 2).
# Environment: ENCODER_STEPS (default 3000; other values go to <results>/width-cC-sSTEPS/ and
# benchmarks/results/width-cC-sSTEPS-*), BLENDS (default "linear tangent"), AUGMENT (pixels of
# `b2m train encoder --augment-shift`, default 0; other values add -aAUGMENT to the names), ENCODER_SEED
# (`b2m train encoder --seed`, default 0; other values add -eSEED to the names; the densities keep seed 0):
#   AUGMENT=4 BLENDS=linear bash benchmarks/encoder_width.sh results 64
#   ENCODER_SEED=1 AUGMENT=2 BLENDS=linear bash benchmarks/encoder_width.sh results 64
set -euo pipefail
R=${1:-results}; C=${2:-32}; S=${ENCODER_STEPS:-3000}; BLENDS=${BLENDS:-linear tangent}; A=${AUGMENT:-0}
ES=${ENCODER_SEED:-0}
NAME=width-c$C$( [ $S = 3000 ] || echo -s$S )$( [ $A = 0 ] || echo -a$A )$( [ $ES = 0 ] || echo -e$ES )
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/$NAME; ENC=$OUT/encoder; mkdir -p $OUT
source benchmarks/common.sh
[ -f $ENC/model.safetensors ] || $B train encoder --data $R/data/explore.hdf5 --out $ENC --channels $C --steps $S --augment-shift $A --seed $ES --overwrite \
    --diagnose-data $R/data/pick-and-drop.hdf5 $R/data/push.hdf5 2>&1 | tr '\r' '\n' | grep -a "^encoder"
.venv/bin/python -c "import json,sys; m=json.load(open(sys.argv[1])); print('encoder training', round(m['train_time_s']), 's')" $ENC/metrics.json
for task in pick-and-drop push; do
  train_density $R/data/$task.hdf5 $ENC $OUT/density-$task
  f=benchmarks/results/$NAME-$task.json
  [ -f $f ] || .venv/bin/python benchmarks/bench_method.py --task $task --data $R/data/$task.hdf5 \
      --explore $R/data/explore.hdf5 --encoder $ENC --policy $RUNS/bc-$task --density $OUT/density-$task --out $f \
      2>&1 | tr '\r' '\n' | grep -av "it/s\|s/it"
done
cell() {  # seed, task, policy, condition, blend
  local f=$OUT/s$1-$2-$3-$4$( [ $5 = linear ] || echo -$5 ).json
  [ -f $f ] || $B eval --task $2 --condition $4 --policy $RUNS/$3 --encoder $ENC --density $OUT/density-$2 \
      --blend $5 --seed $1 --out $f > /dev/null
  show $f "seed $1 $3 $4 BC+R $5, $C-channel encoder ($S steps, shift $A, seed $ES):"
}
for blend in $BLENDS; do
  for s in 0 1 2; do
    for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
      for c in nominal perturbed; do cell $s pick-and-drop $pol $c $blend; done
    done
    cell $s push bc-push nominal $blend
  done
done
# Pooled over the three evaluation seeds, beside the 64-channel encoder's cells (seed 0 from the tables,
# seeds 1 and 2 from benchmarks/blend_variants.sh, when they exist).
pool() {  # label, c32 file stem, table cell, blend_variants stem
  local files=($OUT/s{0,1,2}-$2.json) ref=($R/evals/$3.json $R/blend/s1-$4.json $R/blend/s2-$4.json) args
  args=(--group "$1, $C channels, $S steps, shift $A, encoder seed $ES" "${files[@]}")
  [ -f ${ref[2]} ] && args+=(--group "$1, 64 channels" "${ref[@]}")
  .venv/bin/python benchmarks/pool_cells.py "${args[@]}"
}
for blend in $BLENDS; do
  sfx=$( [ $blend = linear ] || echo -$blend ); t=$( [ $blend = linear ] && echo BCpR || echo BCpR-tangent )
  pool "$blend nominal" pick-and-drop-bc-pick-and-drop-nominal$sfx pick-and-drop-nominal-$t nominal-$blend
  pool "$blend perturbed" pick-and-drop-bc-pick-and-drop-perturbed$sfx pick-and-drop-perturbed-$t perturbed-$blend
  pool "$blend shifted nominal" pick-and-drop-bc-pick-and-drop-shift1-nominal$sfx pick-and-drop-shifted-nominal-$t shifted-nominal-$blend
  pool "$blend shifted perturbed" pick-and-drop-bc-pick-and-drop-shift1-perturbed$sfx pick-and-drop-shifted-perturbed-$t shifted-perturbed-$blend
  pool "$blend push" push-bc-push-nominal$sfx push-nominal-$t push-$blend
done
