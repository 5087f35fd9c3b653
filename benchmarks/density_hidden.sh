#!/usr/bin/env bash
# A wider FC after the density's o_0 trunk (`b2m train density --hidden H`, b2m's; the paper's 16) over density seeds.
#   bash benchmarks/density_hidden.sh [results] [H] [SEEDS...]
# Why: `b2m diagnose density` finds 10-15 of the first FC's 16 units dead on every density of the AVX2 AMD's
# reproduction, and everything the mixture knows of o_0 passes through them. On a `b2m reproduce` folder, with
# its encoder, data and BCs, for density seeds 0, 1 and 2 (DSEEDS=...), one seed at a time: trains the
# pick-and-drop and push densities with --hidden H (default 64; <results>/runs/density-<task>-dS-hH), evaluates
# BC+R (the paper's blend and gate; BLEND=tangent for b2m's, names end in -tangent) in the four pick-and-drop
# BC+R cells and push nominal on the given evaluation seeds (default 3 4; 100 episodes each; JSONs in
# <results>/density-hidden/), then runs `b2m diagnose density` (100 probes) on both densities, into
# benchmarks/results/density-hidden/density-<task>-dS-hH.json. The H = 16 rows to compare with are those of
# `benchmarks/density_warmup.sh` (warmup 0). Stages whose output exists are reused. PERSIST=K and RELEASE=R pass
# `--gate-persist K --gate-release R` (names end in -pK-rR), e.g. the tables' `BC+R debounced` on density seed 0:
#   DSEEDS=0 BLEND=tangent PERSIST=3 RELEASE=3 bash benchmarks/density_hidden.sh results 64 0 1 2
# DIAG=DIR puts the diagnose JSONs in DIR instead (another results folder's densities of the same names, e.g. those
# of `b2m reproduce --seed 1 --out results-seed1`, would otherwise be skipped as already diagnosed):
#   DIAG=benchmarks/results/density-hidden-seed1 DSEEDS=1 bash benchmarks/density_hidden.sh results-seed1 64 7 8 9
set -euo pipefail
R=${1:-results}; H=${2:-64}; shift 2 || shift $#
SEEDS=${*:-3 4}
DSEEDS=${DSEEDS:-0 1 2}
BLEND=${BLEND:-linear}
PERSIST=${PERSIST:-1}; RELEASE=${RELEASE:-1}
GTAG=$( [ "$PERSIST$RELEASE" = 11 ] || echo -p$PERSIST-r$RELEASE )
TAG=$( [ $BLEND = linear ] || echo -$BLEND )$GTAG
GATE=(--gate-persist $PERSIST --gate-release $RELEASE)
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/density-hidden; DIAG=${DIAG:-benchmarks/results/density-hidden}
mkdir -p $OUT $DIAG
source benchmarks/common.sh
for d in $DSEEDS; do
  for task in pick-and-drop push; do
    DENSITY_HIDDEN=$H train_density $R/data/$task.hdf5 $RUNS/encoder $RUNS/density-$task-d$d-h$H --seed $d
  done
  for s in $SEEDS; do
    for c in nominal perturbed; do
      for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
        f=$OUT/s$s-$pol-$c-d$d-h$H$TAG.json
        [ -f $f ] || $B eval --task pick-and-drop --condition $c --policy $RUNS/$pol --encoder $RUNS/encoder \
            --density $RUNS/density-pick-and-drop-d$d-h$H --blend $BLEND "${GATE[@]}" --seed $s --out $f > /dev/null
        show $f "seed $s $pol $c BC+R $BLEND$GTAG, density seed $d, hidden $H:"
      done
    done
    f=$OUT/s$s-bc-push-nominal-d$d-h$H$TAG.json
    [ -f $f ] || $B eval --task push --condition nominal --policy $RUNS/bc-push --encoder $RUNS/encoder \
        --density $RUNS/density-push-d$d-h$H --blend $BLEND "${GATE[@]}" --seed $s --out $f > /dev/null
    show $f "seed $s bc-push nominal BC+R $BLEND$GTAG, density seed $d, hidden $H:"
  done
  for task in pick-and-drop push; do
    j=$DIAG/density-$task-d$d-h$H.json
    [ -f $j ] || { $B diagnose density $RUNS/density-$task-d$d-h$H --out $OUT/diag-$task-d$d-h$H 2>/dev/null \
        | grep -a "reads o_0\|trunk\|AUROC\|NLL"; cp $OUT/diag-$task-d$d-h$H/diagnostics.json $j; }
  done
done
echo DONE
