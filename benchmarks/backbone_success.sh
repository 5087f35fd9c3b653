#!/usr/bin/env bash
# Success of the two BC backbones, with and without recovery, on the reproduced tables' seeds.
#   bash benchmarks/backbone_success.sh [results] [STEPS...]
# Trains `b2m train policy --backbone resnet18` on <results>/data/pick-and-drop.hdf5 for each STEPS
# (default: 350, about the small CNN's training time here, and 1250), then evaluates BC and BC+R
# (the reproduction's encoder and density), nominal and perturbed, 100 episodes, on each evaluation
# seed of SEEDS (default: 0). PRECISION (default fp32, as `--preset paper-resnet18`) is BC's --precision.
# VARIANT: pick-and-drop (default), shifted (the same with --shift-actions 1) or push (nominal only).
# TRAIN_SEED (default 0, the preset's) is BC's training --seed.
# Runs land in <results>/backbones/; prints drop counts and each run's training time.
set -euo pipefail
R=${1:-results}; shift || true
STEPS=${*:-350 1250}
PRECISION=${PRECISION:-fp32}; SEEDS=${SEEDS:-0}; VARIANT=${VARIANT:-pick-and-drop}; TRAIN_SEED=${TRAIN_SEED:-0}
case $VARIANT in
  pick-and-drop) TASK=pick-and-drop; FLAGS=(); CONDS="nominal perturbed" ;;
  shifted) TASK=pick-and-drop; FLAGS=(--shift-actions 1); CONDS="nominal perturbed" ;;
  push) TASK=push; FLAGS=(); CONDS=nominal ;;
  *) echo "VARIANT must be pick-and-drop, shifted or push, not $VARIANT" >&2; exit 2 ;;
esac
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/backbones; mkdir -p $OUT
source benchmarks/common.sh; export SHOW_LENGTH=1
for s in $STEPS; do
  tag=resnet18-$s$([ $PRECISION = fp32 ] || echo -$PRECISION)$([ $VARIANT = pick-and-drop ] || echo -$VARIANT)$([ $TRAIN_SEED = 0 ] || echo -t$TRAIN_SEED)
  run=$OUT/bc-$tag
  $B train policy --backbone resnet18 --data $R/data/$TASK.hdf5 --out $run --steps $s ${FLAGS[@]+"${FLAGS[@]}"} \
     --eval-every $((s / 5)) --precision $PRECISION --seed $TRAIN_SEED --overwrite > $OUT/train-$tag.log 2>&1
  .venv/bin/python -c "import json,sys; print(sys.argv[1], 'train_time_s', round(json.load(open(sys.argv[1] + '/metrics.json'))['train_time_s'], 1))" $run
  for seed in $SEEDS; do
    sfx=$([ $seed = 0 ] || echo -seed$seed)
    for c in $CONDS; do
      $B eval --task $TASK --condition $c --policy $run --seed $seed --out $OUT/$tag-bc-$c$sfx.json > /dev/null
      show $OUT/$tag-bc-$c$sfx.json "$tag, seed $seed, BC, $c:"
      $B eval --task $TASK --condition $c --policy $run --encoder $RUNS/encoder --seed $seed \
         --density $RUNS/density-$TASK --blend linear --out $OUT/$tag-bcr-$c$sfx.json > /dev/null
      show $OUT/$tag-bcr-$c$sfx.json "$tag, seed $seed, BC+R, $c:"
    done
  done
done
