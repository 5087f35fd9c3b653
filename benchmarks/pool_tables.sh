#!/usr/bin/env bash
# Every cell of the tables pooled over evaluation seeds 0-2: seed 0 from `b2m reproduce` (<results>/evals/), seeds
# 1 and 2 from `bash benchmarks/blend_variants.sh <results> 1 2` and `PERSIST=3 SKIP_BC=1 BLENDS=linear bash
# benchmarks/blend_variants.sh <results> 1 2` (<results>/blend/).
#   bash benchmarks/pool_tables.sh [results] [SEEDS...]
# Other seeds (e.g. `3 4`, disjoint from the tables') are read from <results>/blend/; seed 0, where it is asked for,
# always from <results>/evals/ (rows the reproduction does not run: blend/).
# Prints one line per cell and method (BC, BC+R linear, tangent, persist 3, and tangent persist 3 release 3, the
# reproduction's `BC+R debounced`; every row but BC and linear only where each seed's file exists): successes,
# rate, 95% Wilson interval.
# Where `PERSIST=3 SKIP_BC=1 BLENDS=tangent bash benchmarks/blend_variants.sh <results> SEEDS` ran, also the
# tangent blend behind the waiting gate (both of b2m's variants at once); where `RELEASE=3 PERSIST=3 SKIP_BC=1
# BLENDS=linear ...` ran, the waiting gate that also waits to hand back with the paper's blend; where
# `PERSIST=K RELEASE=R SKIP_BC=1 BLENDS=tangent ...` ran for the other (K, R) listed below, those too.
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=(${*:-0 1 2}); E=$R/evals; B=$R/blend
args=()
files() {  # cell, its file stem in evals/, suffix in blend/, suffix in evals/ ("": not a reproduction row)
  local s
  for s in "${SEEDS[@]}"; do
    if [ "$s" = 0 ] && [ -n "$4" ]; then echo "$E/$2-$4.json"; else echo "$B/s$s-$1-$3.json"; fi
  done
}
for cell in nominal perturbed shifted-nominal shifted-perturbed push; do
  case $cell in push) e0=push-nominal;; *) e0=pick-and-drop-$cell;; esac
  args+=(--group "$cell BC" $(files $cell $e0 bc BC))
  args+=(--group "$cell BC+R linear" $(files $cell $e0 linear BCpR))
  # rows that only some folders have: pooled where every seed's file exists (<blend suffix>:<evals suffix>:<label>)
  for extra in "tangent:BCpR-tangent:tangent" "linear-p3:BCpR-persist:persist3" \
               "tangent-p3-r3:BCpR-debounced:tangent persist3 release3" "tangent-p3::tangent persist3" \
               "linear-p3-r3::persist3 release3" "tangent-p3-r2::tangent persist3 release2" \
               "tangent-p3-r5::tangent persist3 release5" "tangent-p3-r8::tangent persist3 release8" \
               "tangent-p2-r3::tangent persist2 release3" "tangent-p5-r3::tangent persist5 release3"; do
    IFS=: read -r suffix esuffix label <<< "$extra"
    fs=($(files $cell $e0 $suffix "$esuffix")); have=1
    for f in "${fs[@]}"; do [ -e "$f" ] || have=; done
    if [ -n "$have" ]; then args+=(--group "$cell BC+R $label" "${fs[@]}"); fi
  done
done
.venv/bin/python benchmarks/pool_cells.py "${args[@]}"
