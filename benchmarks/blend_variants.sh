#!/usr/bin/env bash
# The linear blend (the paper's) against the tangent blend, in every BC+R cell of the tables.
#   bash benchmarks/blend_variants.sh [results] [SEEDS...]
# For each evaluation seed (default: 1 and 2, disjoint from the tables' 0), runs `b2m eval` of BC+R with
# `--blend linear` and `--blend tangent` on the runs of a `b2m reproduce` folder: pick-and-drop nominal and
# perturbed, the shifted-action BC nominal and perturbed, push nominal; 100 episodes each. BC alone is run
# on the same seeds for reference. Eval JSONs land in <results>/blend/; prints one line per cell.
# Environment: BLENDS (default "linear tangent"); DENSITY_SUFFIX, appended to the density run's name
# ("-ensemble" for a `--preset paper-ensemble` folder, whose BC+R uses density-<task>-ensemble):
#   BLENDS=tangent DENSITY_SUFFIX=-ensemble bash benchmarks/blend_variants.sh results-ensemble 1 2
# PERSIST=K passes `--gate-persist K` to BC+R (names end in -pK); SKIP_BC=1 skips the BC cells (they do not
# depend on the blend or the gate):
#   PERSIST=3 SKIP_BC=1 bash benchmarks/blend_variants.sh results 0 1 2
# ETA_SCALE=X passes `--eta` X times the density run's calibrated eta (names end in -eX):
#   ETA_SCALE=1.5 PERSIST=3 SKIP_BC=1 BLENDS=linear bash benchmarks/blend_variants.sh results 1
# HYST=H passes `--gate-hysteresis H` (nats; names end in -hH):
#   HYST=1.5 SKIP_BC=1 BLENDS=linear bash benchmarks/blend_variants.sh results 1
# RELEASE=R passes `--gate-release R` (recovery hands back after R steps on the data in a row; names end in -rR):
#   RELEASE=3 PERSIST=3 SKIP_BC=1 BLENDS="linear tangent" bash benchmarks/blend_variants.sh results 3 4
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-1 2}
BLENDS=${BLENDS:-linear tangent}; SUFFIX=${DENSITY_SUFFIX:-}; PERSIST=${PERSIST:-1}; SKIP_BC=${SKIP_BC:-}; ETA_SCALE=${ETA_SCALE:-1}; HYST=${HYST:-0}; RELEASE=${RELEASE:-1}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; OUT=$R/blend; mkdir -p $OUT
source benchmarks/common.sh
cell() {  # seed, label, task, policy, density, condition
  local s=$1 label=$2 task=$3 pol=$4 den=$5$SUFFIX c=$6 tag=${SUFFIX#-}
  [ "$PERSIST" = 1 ] || tag=${tag:+$tag-}p$PERSIST
  [ "$HYST" = 0 ] || tag=${tag:+$tag-}h$HYST
  [ "$RELEASE" = 1 ] || tag=${tag:+$tag-}r$RELEASE
  local eta=()
  if [ "$ETA_SCALE" != 1 ]; then
    tag=${tag:+$tag-}e$ETA_SCALE
    eta=(--eta "$(.venv/bin/python -c "import json,sys; print(float(sys.argv[2]) * json.load(open(sys.argv[1]))['calibration']['eta'])" $RUNS/$den/config.json $ETA_SCALE)")
  fi
  if [ -z "$SKIP_BC" ]; then
    $B eval --task $task --condition $c --policy $RUNS/$pol --seed $s --out $OUT/s$s-$label-bc.json > /dev/null
    show $OUT/s$s-$label-bc.json "seed $s $label BC:"
  fi
  for blend in $BLENDS; do
    local f=$OUT/s$s-$label-$blend${tag:+-$tag}.json
    $B eval --task $task --condition $c --policy $RUNS/$pol --encoder $RUNS/encoder --density $RUNS/$den \
       --blend $blend --gate-persist $PERSIST --gate-hysteresis $HYST --gate-release $RELEASE "${eta[@]}" --seed $s --out $f > /dev/null
    show $f "seed $s $label BC+R $blend${tag:+ $tag}:"
  done
}
for s in $SEEDS; do
  cell $s nominal pick-and-drop bc-pick-and-drop density-pick-and-drop nominal
  cell $s perturbed pick-and-drop bc-pick-and-drop density-pick-and-drop perturbed
  cell $s shifted-nominal pick-and-drop bc-pick-and-drop-shift1 density-pick-and-drop nominal
  cell $s shifted-perturbed pick-and-drop bc-pick-and-drop-shift1 density-pick-and-drop perturbed
  cell $s push push bc-push density-push nominal
done
