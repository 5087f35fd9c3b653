#!/usr/bin/env bash
# The tables' rows on evaluation seeds that no choice ever saw, in every cell: BC alone, the paper's method
# (`BC+R`), b2m's `BC+R tangent`, `BC+R persist` (--gate-persist 3) and `BC+R debounced` (tangent blend,
# --gate-persist 3 --gate-release 3), and the demonstrator.
#   bash benchmarks/held_out_seeds.sh [results] [SEEDS...]        (default: results 7 8 9)
# Why: b2m's gate windows and blend were compared on evaluation seeds 0-4 of the slower AMD's models, the tables'
# included, and the eps quantile on seeds 3-6 of the Intel models; a row chosen on some seeds can look better on
# them than it is. Seeds 7 and up were never evaluated before 2026-12-24. 100 episodes a cell and seed; the
# BC and BC+R cells land in <results>/blend/ (benchmarks/blend_variants.sh, reused when there), the
# demonstrator's in <results>/held-out-expert/. Prints the pooled table (benchmarks/pool_tables.sh) and the
# demonstrator's pooled rates; pair the rows with
#   python benchmarks/paired_cells.py --results results --seeds 7 8 9 --row tangent-persist3-release3 [--against linear]
set -euo pipefail
R=${1:-results}; shift || true
SEEDS=${*:-7 8 9}
for s in $SEEDS; do  # 0-6 chose the rows (see above): on them this would not be a held-out test
  [ "$s" -ge 7 ] || { echo "held_out_seeds.sh: evaluation seed $s was used to choose the tables' rows; pass seeds 7 and up" >&2; exit 2; }
done
export MUJOCO_GL=egl
missing() {  # SUFFIX: true when some seed lacks a cell of that blend/ suffix (so blend_variants.sh must run)
  local s c
  for s in $SEEDS; do for c in nominal perturbed shifted-nominal shifted-perturbed push; do
    [ -f $R/blend/s$s-$c-$1.json ] || return 0
  done; done
  return 1
}
if missing bc || missing linear; then BLENDS=linear bash benchmarks/blend_variants.sh $R $SEEDS; fi
if missing tangent-p3-r3; then
  RELEASE=3 PERSIST=3 SKIP_BC=1 BLENDS=tangent bash benchmarks/blend_variants.sh $R $SEEDS
fi
if missing tangent; then SKIP_BC=1 BLENDS=tangent bash benchmarks/blend_variants.sh $R $SEEDS; fi
if missing linear-p3; then PERSIST=3 SKIP_BC=1 BLENDS=linear bash benchmarks/blend_variants.sh $R $SEEDS; fi
E=$R/held-out-expert; mkdir -p $E
groups=()
for c in nominal perturbed push; do
  task=pick-and-drop cond=$c; [ $c = push ] && { task=push; cond=nominal; }
  files=()
  for s in $SEEDS; do
    f=$E/s$s-$task-$cond-expert.json
    [ -f $f ] || .venv/bin/b2m eval --task $task --condition $cond --expert --seed $s --out $f > /dev/null
    files+=($f)
  done
  groups+=(--group "$c demonstrator" "${files[@]}")
done
bash benchmarks/pool_tables.sh $R $SEEDS
.venv/bin/python benchmarks/pool_cells.py "${groups[@]}"
