#!/usr/bin/env bash
# Does choosing an ensemble's members by their valid NLL bring back its rescue?
#   bash benchmarks/ensemble_members.sh [results-ensemble] [SEEDS...]
# On a `b2m reproduce --preset paper-ensemble` folder (pick-and-drop density seeds 0, 1, 2): trains
# density seeds 3 and 4 like the preset's (runs that exist are reused), keeps the three of seeds 0-4
# with the best valid NLL (the rule was fixed before any of them was evaluated), `b2m ensemble`s them into
# runs/density-pick-and-drop-top3, and evaluates BC+R with it and `--blend tangent`: nominal and perturbed,
# with the BC and the shifted-action BC, on each evaluation seed (default 0 1 2); 100 episodes per cell,
# cached by file. Compare with the preset's own ensemble (evals/ and blend/ of the same folder).
set -euo pipefail
R=${1:-results-ensemble}; shift || true
SEEDS=${*:-0 1 2}
export MUJOCO_GL=egl
B=.venv/bin/b2m; RUNS=$R/runs; D=$R/data/pick-and-drop.hdf5; OUT=$R/top3; mkdir -p $OUT
source benchmarks/common.sh
for s in 3 4; do train_density $D $RUNS/encoder $RUNS/density-pick-and-drop-seed$s --seed $s; done
members=$(.venv/bin/python - "$RUNS" <<'EOF'
import json, sys
from pathlib import Path
runs = Path(sys.argv[1])
names = ["density-pick-and-drop"] + [f"density-pick-and-drop-seed{s}" for s in range(1, 5)]
nll = {n: json.loads((runs / n / "metrics.json").read_text())["best_valid"] for n in names}
for n in names:
    print(f"{n}: valid NLL {nll[n]:.3f}", file=sys.stderr)
print(" ".join(str(runs / n) for n in sorted(names, key=nll.get)[:3]))
EOF
)
echo "members: $members"
[ -f $RUNS/density-pick-and-drop-top3/model.safetensors ] || $B ensemble --members $members --data $D \
    --encoder $RUNS/encoder --out $RUNS/density-pick-and-drop-top3 --overwrite > /dev/null
for s in $SEEDS; do
  for pol in bc-pick-and-drop bc-pick-and-drop-shift1; do
    for c in nominal perturbed; do
      f=$OUT/s$s-$pol-$c-tangent.json
      [ -f $f ] || $B eval --task pick-and-drop --condition $c --policy $RUNS/$pol --encoder $RUNS/encoder \
          --density $RUNS/density-pick-and-drop-top3 --blend tangent --seed $s --out $f > /dev/null
      show $f "seed $s $pol $c BC+R tangent, top-3 ensemble:"
    done
  done
done
