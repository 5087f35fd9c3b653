#!/usr/bin/env bash
# The density with o_0 centred on the training first images' mean (`b2m train density --o0-mean-image`)
# against the default (o_0 - 0.5): does a density that reads o_0 more reliably rescue more?
#   bash benchmarks/density_mean_image.sh [results]
# On the runs of a `b2m reproduce` folder, with its encoder and data:
# 1. trains the pick-and-drop density with --o0-mean-image for seeds 0, 1 and 2, and push for seed 0
#    (<results>/mean-image/density-*; runs that exist are reused);
# 2. probes them offline beside the default densities (benchmarks/density_probes.py: valid NLL, AUROC,
#    recovery alone; JSONs in <results>/mean-image/); the default seeds 1 and 2 are read from
#    <results>/../<results>-ensemble/runs if a `--preset paper-ensemble` copy exists there;
# 3. evaluates BC+R with the seed-0 mean-image density, linear and tangent blend: pick-and-drop nominal
#    and perturbed with the BC and the shifted-action BC on evaluation seed 0, and perturbed on seed 1;
#    100 episodes each, cached by file. Compare with <results>/evals and <results>/blend.
set -euo pipefail
R=${1:-results}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/mean-image; mkdir -p $OUT
source benchmarks/common.sh
train() { train_density $R/data/$1.hdf5 $RUNS/encoder $OUT/density-$1-s$2 --o0-mean-image --seed $2; }  # task, seed
for s in 0 1 2; do train pick-and-drop $s; done
train push 0
ens=${R%/}-ensemble/runs; defaults=(runs/density-pick-and-drop)
[ -d $ens/density-pick-and-drop-seed1 ] && defaults+=(../$ens/density-pick-and-drop-seed1 ../$ens/density-pick-and-drop-seed2)
.venv/bin/python benchmarks/density_probes.py --results $R --densities "${defaults[@]}" \
    mean-image/density-pick-and-drop-s0 mean-image/density-pick-and-drop-s1 mean-image/density-pick-and-drop-s2 \
    --out $OUT/probes-pick-and-drop.json 2>&1 | grep -a "^density"
.venv/bin/python benchmarks/density_probes.py --results $R --task push --densities runs/density-push \
    mean-image/density-push-s0 --out $OUT/probes-push.json 2>&1 | grep -a "^density"
cell() {  # seed, policy, condition, blend
  local f=$OUT/s$1-$2-$3-$4.json
  [ -f $f ] || $B eval --task pick-and-drop --condition $3 --policy $RUNS/$2 --encoder $RUNS/encoder \
      --density $OUT/density-pick-and-drop-s0 --blend $4 --seed $1 --out $f > /dev/null
  show $f "seed $1 $2 $3 BC+R $4, mean-image density:"
}
for blend in linear tangent; do
  for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
    for c in nominal perturbed; do cell 0 $pol $c $blend; done
  done
  cell 1 bc-pick-and-drop perturbed $blend
done
