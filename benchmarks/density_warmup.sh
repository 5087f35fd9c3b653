#!/usr/bin/env bash
# A warmup of the density's lr (`b2m train density --warmup-steps W`, b2m's) against none, over density training seeds.
#   bash benchmarks/density_warmup.sh [results] [W] [SEEDS...]
# On a `b2m reproduce` folder, with its encoder, data and BCs: for density seeds 0, 1 and 2 (DSEEDS=...), trains the
# pick-and-drop and push densities on <results>/runs/encoder with no warmup (<results>/runs/density-<task>-dS; seed 0
# is the reproduction's own density-<task>, reused) and with W warmup steps (default 200; density-<task>-dS-wW), then
# evaluates BC+R (the paper's blend and gate; BLEND=tangent for b2m's blend, names end in -tangent) in the four
# pick-and-drop BC+R cells and push nominal on the given evaluation seeds (default 3 4, disjoint from the tables';
# 100 episodes each; JSONs in <results>/density-warmup/). The seed-0 rows without warmup are those of
# `bash benchmarks/blend_variants.sh results 3 4` (<results>/blend/), which this script reads rather than reruns.
# Then `benchmarks/density_probes.py` (valid NLL, how much each density reads o_0, OOD AUROC, recovery alone) on
# every density, into benchmarks/results/density-warmup-<task>.json (PROBES=0 skips them, e.g. for the tangent cells:
# PROBES=0 BLEND=tangent bash benchmarks/density_warmup.sh results 200 3 4). Stages whose output exists are reused.
set -euo pipefail
R=${1:-results}; W=${2:-200}; shift 2 || shift $#
SEEDS=${*:-3 4}
DSEEDS=${DSEEDS:-0 1 2}
BLEND=${BLEND:-linear}
TAG=$( [ $BLEND = linear ] || echo -$BLEND )
WS=0; [ $W = 0 ] || WS="0 $W"  # the warmups trained and evaluated: none, and W unless W is 0
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/density-warmup
mkdir -p $OUT
source benchmarks/common.sh
name() {  # task, density seed, warmup -> the density run's folder name
  local n=density-$1; [ $2 = 0 ] && [ $3 = 0 ] && { echo $n; return; }
  echo $n-d$2$( [ $3 = 0 ] || echo -w$3 )
}
for d in $DSEEDS; do
  for w in $WS; do
    for task in pick-and-drop push; do
      train_density $R/data/$task.hdf5 $RUNS/encoder $RUNS/$(name $task $d $w) --seed $d --warmup-steps $w
    done
  done
done
cell() {  # seed, task, BC run, condition, density seed, warmup
  local s=$1 task=$2 pol=$3 c=$4 d=$5 w=$6 f=$OUT/s$1-$3-$4-d$5-w$6$TAG.json
  [ -f $f ] || $B eval --task $task --condition $c --policy $RUNS/$pol --encoder $RUNS/encoder \
      --density $RUNS/$(name $task $d $w) --blend $BLEND --seed $s --out $f > /dev/null
  show $f "seed $s $pol $c BC+R $BLEND, density seed $d, warmup $w:"
}
for s in $SEEDS; do
  for d in $DSEEDS; do
    for w in $WS; do
      [ $d = 0 ] && [ $w = 0 ] && continue  # the reproduction's density: <results>/blend/ (blend_variants.sh)
      for c in nominal perturbed; do
        for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do cell $s pick-and-drop $pol $c $d $w; done
      done
      cell $s push bc-push nominal $d $w
    done
  done
done
[ "${PROBES:-1}" = 0 ] && exit 0
for task in pick-and-drop push; do
  runs=(); for d in $DSEEDS; do for w in $WS; do runs+=(runs/$(name $task $d $w)); done; done
  .venv/bin/python benchmarks/density_probes.py --results $R --task $task --densities "${runs[@]}" \
      --out benchmarks/results/density-warmup-$task.json
done
