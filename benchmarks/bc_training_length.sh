#!/usr/bin/env bash
# How long to train the small-CNN BC: what the training length does to BC alone and to BC+R.
#   bash benchmarks/bc_training_length.sh [results] [SEEDS]     (default: results "1 2 0")
# Trains pick-and-drop BC variants on <results>/data/pick-and-drop.hdf5 (the previous default,
# 2500 steps in fp32; 2500 steps at lr 1e-3; 5000 steps in fp32; 5000 steps in bf16 with
# training seeds 0 and 1), then evaluates each alone and with recovery (the reproduction's
# encoder and density, linear blend) under nominal and perturbed, 100 episodes per cell, on the
# evaluation seeds given (1 and 2 are disjoint from the tables' seed 0). Runs and JSONs are cached
# by file in <results>/bc-length/; prints grasp and drop counts.
set -euo pipefail
R=${1:-results}; SEEDS=${2:-"1 2 0"}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/bc-length; mkdir -p $OUT
source benchmarks/common.sh
train() {  # name args...
  local name=$1; shift
  [ -f $OUT/$name/model.safetensors ] || $B train policy --data $R/data/pick-and-drop.hdf5 --out $OUT/$name \
    --overwrite "$@" > $OUT/$name.log 2>&1
  [ -f $OUT/$name.log ] && tr '\r' '\n' < $OUT/$name.log | grep -a "^policy:" | sed "s/^/$name /" || true
}
train steps2500-fp32 --steps 2500 --precision fp32
train steps2500-fp32-lr1e-3 --steps 2500 --precision fp32 --lr 1e-3
train steps5000-fp32 --steps 5000 --precision fp32
train steps5000-bf16 --steps 5000 --precision bf16
train steps5000-bf16-seed1 --steps 5000 --precision bf16 --seed 1
for name in steps2500-fp32 steps2500-fp32-lr1e-3 steps5000-fp32 steps5000-bf16 steps5000-bf16-seed1; do
  for s in $SEEDS; do
    for c in nominal perturbed; do
      for who in bc bcr; do
        f=$OUT/$name-$who-$c-seed$s.json; extra=()
        [ $who = bcr ] && extra=(--encoder $RUNS/encoder --density $RUNS/density-pick-and-drop --blend linear)
        [ -f $f ] || $B eval --task pick-and-drop --condition $c --episodes 100 --seed $s --policy $OUT/$name \
          "${extra[@]}" --out $f > /dev/null
        show $f "$name $who $c seed $s:"
      done
    done
  done
done
