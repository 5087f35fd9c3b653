"""Bar chart of `benchmarks/selftrain.sh`'s cells: drop % with Wilson intervals, BC (red) and BC+R (blue).

    python benchmarks/plot_selftrain.py [--evals benchmarks/results/selftrain] [--seed 0]

Writes <evals>/selftrain-seed<seed>.png from the eval JSONs the script left there.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import tyro

from b2m.viz.plots import success_bars

# (file label, chart label), in the README table's order
LABELS = [("round0", "120 demos"), ("round1", "round 1 (+70 rollouts)"), ("demos190", "190 demos"),
          ("round2-cap70", "round 2 capped (+70)"), ("demos260", "260 demos"), ("round2", "round 2 (+190)"),
          ("demos380", "380 demos")]


@dataclass(frozen=True)
class Args:
    evals: Path = Path("benchmarks/results/selftrain")
    """Folder of the eval JSONs (s<seed>-<label>-<condition>-bc[r].json)."""
    seed: int = 0
    """Evaluation seed to plot."""


def main(args: Args) -> None:
    rows = []
    for condition in ("nominal", "perturbed"):
        for label, name in LABELS:
            for method, suffix in (("bc", "BC"), ("bcr", "BC+R")):
                f = args.evals / f"s{args.seed}-{label}-{condition}-{method}.json"
                if not f.exists():
                    continue
                drop = json.loads(f.read_text())["rates"]["drop"]
                rows.append({"label": f"{condition}: {name}, {suffix}", "rate": drop["rate"], "ci95": drop["ci95"]})
    if not rows:
        raise SystemExit(f"no eval JSONs for seed {args.seed} in {args.evals}; run benchmarks/selftrain.sh first")
    out = success_bars(rows, args.evals / f"selftrain-seed{args.seed}.png")
    print(f"wrote {out} ({len(rows)} bars)")


if __name__ == "__main__":
    main(tyro.cli(Args))
