#!/usr/bin/env bash
# Image-size ablation on pick-and-drop: the paper preset's data and default training at another
# camera size, then BC and BC+recovery, nominal and perturbed, 100 episodes on the tables' seeds
# (eval seed 0) and on disjoint ones (seed 1).
#   bash benchmarks/ablate_image_size.sh [SIZE=96] [OUT=results/image-SIZE]
# Prints each stage's wall time, the encoder diagnostics and the grasp / drop counts;
# the runs and eval JSONs stay in OUT.
set -euo pipefail
SIZE=${1:-96}; OUT=${2:-results/image-$SIZE}
export MUJOCO_GL=egl
B=.venv/bin/b2m; D=$OUT/data; R=$OUT/runs; E=$OUT/evals
mkdir -p $D $R $E
timed() {  # timed NAME CMD...: run quietly, print the wall time
  local name=$1 t0=$SECONDS; shift
  "$@" > $OUT/$name.log 2>&1
  echo "$name: $((SECONDS - t0)) s"
}
source benchmarks/common.sh
timed collect-explore $B collect explore --image-size $SIZE --out $D/explore.hdf5 --overwrite
timed collect-demos $B collect demos --task pick-and-drop --image-size $SIZE --out $D/pick-and-drop.hdf5 --overwrite
timed train-encoder $B train encoder --data $D/explore.hdf5 --out $R/encoder --overwrite --diagnose-data $D/pick-and-drop.hdf5
grep -a "^encoder:" $OUT/train-encoder.log
timed train-policy $B train policy --data $D/pick-and-drop.hdf5 --out $R/bc-pick-and-drop --overwrite
timed train-density $B train density --hidden ${DENSITY_HIDDEN:-16} --data $D/pick-and-drop.hdf5 --encoder $R/encoder --out $R/density-pick-and-drop --overwrite
grep -a "^density:" $OUT/train-density.log
BCR="--encoder $R/encoder --density $R/density-pick-and-drop --blend linear"  # the paper's blend, as measured
for s in 0 1; do
  for c in nominal perturbed; do
    $B eval --task pick-and-drop --condition $c --episodes 100 --seed $s --policy $R/bc-pick-and-drop \
      --out $E/$c-bc-seed$s.json > /dev/null 2>&1
    show $E/$c-bc-seed$s.json "seed $s $c BC"
    $B eval --task pick-and-drop --condition $c --episodes 100 --seed $s --policy $R/bc-pick-and-drop $BCR \
      --out $E/$c-bcr-seed$s.json > /dev/null 2>&1
    show $E/$c-bcr-seed$s.json "seed $s $c BC+R"
  done
done
