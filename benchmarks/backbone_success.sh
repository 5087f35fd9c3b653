#!/usr/bin/env bash
# Success of the two BC backbones, with and without recovery, on the reproduced tables' seeds.
#   bash benchmarks/backbone_success.sh [results] [STEPS...]
# Trains `b2m train policy --backbone resnet18` on <results>/data/pick-and-drop.hdf5 for each STEPS
# (default: 350, about the small CNN's training time here, and 1250), then evaluates BC and BC+R
# (the reproduction's encoder and density), nominal and perturbed, 100 episodes, --seed 0.
# Runs land in <results>/backbones/; prints drop counts and each run's training time.
set -euo pipefail
R=${1:-results}; shift || true
STEPS=${*:-350 1250}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/backbones; mkdir -p $OUT
source benchmarks/common.sh; export SHOW_LENGTH=1
for s in $STEPS; do
  run=$OUT/bc-resnet18-$s
  $B train policy --backbone resnet18 --data $R/data/pick-and-drop.hdf5 --out $run --steps $s \
     --eval-every $((s / 5)) --precision fp32 --overwrite > $OUT/train-resnet18-$s.log 2>&1
  .venv/bin/python -c "import json,sys; print(sys.argv[1], 'train_time_s', round(json.load(open(sys.argv[1] + '/metrics.json'))['train_time_s'], 1))" $run
  for c in nominal perturbed; do
    $B eval --task pick-and-drop --condition $c --policy $run --out $OUT/resnet18-$s-bc-$c.json > /dev/null
    show $OUT/resnet18-$s-bc-$c.json "resnet18 $s steps, BC, $c:"
    $B eval --task pick-and-drop --condition $c --policy $run --encoder $RUNS/encoder \
       --density $RUNS/density-pick-and-drop --blend linear --out $OUT/resnet18-$s-bcr-$c.json > /dev/null
    show $OUT/resnet18-$s-bcr-$c.json "resnet18 $s steps, BC+R, $c:"
  done
done
