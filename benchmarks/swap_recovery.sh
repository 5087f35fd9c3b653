#!/usr/bin/env bash
# One model set's BCs behind another model set's encoder and densities: which part makes a set rescue little.
#   bash benchmarks/swap_recovery.sh BC_RESULTS RECOVERY_RESULTS [SEEDS...]      (default seeds: 7 8 9)
# Why: the models of `b2m reproduce --seed 1` rescue far less after a push than those of `--seed 0` (13.7% against
# 41.0% with `BC+R debounced` on evaluation seeds 7-9), and they differ in every part: data, encoder, BCs and
# densities. BC does not depend on the encoder, and a density describes the demonstrator's states in its
# encoder's latent given o_0 (both sets' demonstrations come from the same demonstrator and task distribution),
# so the BCs of BC_RESULTS can run behind the encoder and densities of RECOVERY_RESULTS without training
# anything. Evaluates BC+R in the four pick-and-drop cells and push nominal (100 episodes each) with BC_RESULTS's
# BCs and RECOVERY_RESULTS's encoder and densities; JSONs in BC_RESULTS/swap/. The paper's blend and gate by
# default; BLEND=tangent PERSIST=3 RELEASE=3 for the tables' `BC+R debounced` (names end in -tangent-p3-r3).
# Pair them with the BC set's own rows (its blend/ cells of benchmarks/held_out_seeds.sh), e.g.
#   python benchmarks/paired_cells.py --results results-seed1 --seeds 7 8 9 --row swap --against linear
#   python benchmarks/paired_cells.py --results results-seed1 --seeds 7 8 9 --row swap-tangent-p3-r3 \
#       --against tangent-persist3-release3
# DENSITY_SUFFIX=-dD-hH takes RECOVERY_RESULTS's densities of another training seed D and width H instead
# (density-<task>-dD-hH, from benchmarks/density_hidden.sh; names gain the suffix before the row's), e.g.
#   DENSITY_SUFFIX=-d1-h16 BLEND=tangent PERSIST=3 RELEASE=3 bash benchmarks/swap_recovery.sh results-seed1 results
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: swap_recovery.sh BC_RESULTS RECOVERY_RESULTS [SEEDS...]" >&2; exit 2; }
A=$1; R=$2; shift 2
SEEDS=${*:-7 8 9}
DS=${DENSITY_SUFFIX:-}
for f in $A/runs/bc-pick-and-drop $A/runs/bc-pick-and-drop-shift1 $A/runs/bc-push $R/runs/encoder \
         $R/runs/density-pick-and-drop$DS $R/runs/density-push$DS; do
  [ -f $f/model.safetensors ] || { echo "swap_recovery.sh: $f has no model.safetensors; run b2m reproduce first" >&2; exit 2; }
done
BLEND=${BLEND:-linear}; PERSIST=${PERSIST:-1}; RELEASE=${RELEASE:-1}
TAG=$( [ $BLEND = linear ] || echo -$BLEND )$( [ "$PERSIST$RELEASE" = 11 ] || echo -p$PERSIST-r$RELEASE )
ROW=${TAG#-}; ROW=${ROW:-paper}${DS:+, density$DS}  # for the printed lines
export MUJOCO_GL=egl
B=.venv/bin/b2m; OUT=$A/swap; mkdir -p $OUT
source benchmarks/common.sh
echo "BCs of $A, encoder and densities of $R" > $OUT/README.txt
for s in $SEEDS; do
  for c in nominal perturbed; do
    for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
      f=$OUT/s$s-$pol-$c$DS$TAG.json
      [ -f $f ] || $B eval --task pick-and-drop --condition $c --policy $A/runs/$pol --encoder $R/runs/encoder \
          --density $R/runs/density-pick-and-drop$DS --blend $BLEND --gate-persist $PERSIST --gate-release $RELEASE \
          --seed $s --out $f > /dev/null
      show $f "seed $s $pol ($A) $c BC+R $ROW, recovery of $R:"
    done
  done
  f=$OUT/s$s-bc-push-nominal$DS$TAG.json
  [ -f $f ] || $B eval --task push --condition nominal --policy $A/runs/bc-push --encoder $R/runs/encoder \
      --density $R/runs/density-push$DS --blend $BLEND --gate-persist $PERSIST --gate-release $RELEASE \
      --seed $s --out $f > /dev/null
  show $f "seed $s bc-push ($A) nominal BC+R $ROW, recovery of $R:"
done
echo DONE
