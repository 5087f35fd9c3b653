#!/usr/bin/env bash
# Pick-and-drop BC that keeps an exponential moving average of its weights (`b2m train policy --ema-decay`).
#   EMA=0.999 bash benchmarks/bc_ema.sh [results] [SEEDS...]
# Retrains the pick-and-drop BC of a `b2m reproduce` folder with the same data, seed and settings plus
# --ema-decay $EMA, into <results>/ema-$EMA/runs/bc-pick-and-drop, beside links to the folder's encoder and
# density. Then evaluates it alone and with recovery (the paper's linear blend), nominal and perturbed, 100
# episodes per cell, on each evaluation seed (default 1 and 2, disjoint from the tables' 0). The JSONs land in
# <results>/ema-$EMA/blend/ under the names benchmarks/blend_variants.sh gives the default BC's in <results>/blend/,
# and each line prints both.
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-1 2}
EMA=${EMA:-0.999}
export MUJOCO_GL=egl
source benchmarks/common.sh
B=.venv/bin/b2m; E=$R/ema-$EMA; mkdir -p $E/runs $E/blend
for run in encoder density-pick-and-drop; do
  ln -sfn "$(realpath $R/runs/$run)" $E/runs/$run
done
[ -f $E/runs/bc-pick-and-drop/model.safetensors ] || $B train policy --data $R/data/pick-and-drop.hdf5 \
    --out $E/runs/bc-pick-and-drop --ema-decay $EMA --overwrite 2>&1 | tr '\r' '\n' | grep -a "^policy:"
for s in $SEEDS; do
  for c in nominal perturbed; do
    $B eval --task pick-and-drop --condition $c --policy $E/runs/bc-pick-and-drop --seed $s \
        --out $E/blend/s$s-$c-bc.json > /dev/null
    $B eval --task pick-and-drop --condition $c --policy $E/runs/bc-pick-and-drop --encoder $E/runs/encoder \
        --density $E/runs/density-pick-and-drop --blend linear --seed $s --out $E/blend/s$s-$c-linear.json > /dev/null
    for kind in bc linear; do
      show $E/blend/s$s-$c-$kind.json "seed $s $c $kind, EMA $EMA:"
      if [ -f $R/blend/s$s-$c-$kind.json ]; then show $R/blend/s$s-$c-$kind.json "seed $s $c $kind, default:"; fi
    done
  done
done
