#!/usr/bin/env bash
# Every cell of the tables pooled over evaluation seeds 0-2: seed 0 from `b2m reproduce` (<results>/evals/), seeds
# 1 and 2 from `bash benchmarks/blend_variants.sh <results> 1 2` and `PERSIST=3 SKIP_BC=1 BLENDS=linear bash
# benchmarks/blend_variants.sh <results> 1 2` (<results>/blend/).
#   bash benchmarks/pool_tables.sh [results]
# Prints one line per cell and method (BC, BC+R linear, tangent, persist 3): successes, rate, 95% Wilson interval.
set -euo pipefail
R=${1:-results}; E=$R/evals; B=$R/blend
args=()
for cell in nominal perturbed shifted-nominal shifted-perturbed push; do
  case $cell in push) e0=push-nominal;; *) e0=pick-and-drop-$cell;; esac
  args+=(--group "$cell BC" $E/$e0-BC.json $B/s1-$cell-bc.json $B/s2-$cell-bc.json)
  args+=(--group "$cell BC+R linear" $E/$e0-BCpR.json $B/s1-$cell-linear.json $B/s2-$cell-linear.json)
  args+=(--group "$cell BC+R tangent" $E/$e0-BCpR-tangent.json $B/s1-$cell-tangent.json $B/s2-$cell-tangent.json)
  args+=(--group "$cell BC+R persist3" $E/$e0-BCpR-persist.json $B/s1-$cell-linear-p3.json $B/s2-$cell-linear-p3.json)
done
.venv/bin/python benchmarks/pool_cells.py "${args[@]}"
