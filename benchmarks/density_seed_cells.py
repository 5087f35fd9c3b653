"""One BC+R row over several density training seeds: each seed's five cells, their mean, and issue 4's targets.

    python benchmarks/density_seed_cells.py --results results --seeds 3 4 \
        --rows density-d{0,1,2,3,4}-h64-tangent-p3-r3 --out benchmarks/results/density-seed-cells-h64-debounced-vs-bc-amd-avx2-s3-4.json

Each of ``--rows`` is a row of `benchmarks/paired_cells.py`, one per density training seed: above, the files of
`benchmarks/density_hidden.sh` with ``BLEND=tangent PERSIST=3 RELEASE=3`` (the tables' `BC+R debounced`) on
the 64-unit densities; for the paper's 16 units, density seed 0 is the reproduction's own density, whose row is
``tangent-persist3-release3``. Each cell is pooled over the evaluation ``--seeds`` and paired, episode by
episode, with ``--against`` (BC alone by default; McNemar p): one reference row for all, or one per row (for
example the same density seed at another width; then the reference line shows the mean of the references and
the mean line the mean of the paired differences). The mean over the rows weighs each alike (every cell has the
same episodes). Why: one density seed can be lucky (with the paper's gate, seed 0 of the 64-unit densities was);
a configuration earns a place in the README only if it holds over the seeds a user could draw.
Targets, issue 4's: perturbed and shifted + perturbed at least 20 points above BC, nominal within 10 of the
demonstrator (100% on evaluation seed 0, the only seed it ran on; so >= 90), push at or above BC. Prints a markdown table.
The rows can also be BC training seeds (`benchmarks/bc_seed_cells.sh`, all three BCs of the tables retrained with
seed S), each against its own BC; the targets are then each row's against its own BC:

    python benchmarks/density_seed_cells.py --results results --seeds 7 8 9 \
        --rows tangent-persist3-release3 bc-seed1-debounced bc-seed2-debounced --against bc bc-seed1 bc-seed2 \
        --out benchmarks/results/bc-seed-cells-seed0-debounced-amd-avx2-s7-9.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from b2m.models.checkpoint import write_json
from paired_cells import BC_SEED_ROWS, CELLS, pair_cell


# issue 4's method targets: cell -> test of (BC+R's rate, BC's rate), in %; shifted nominal has none
TARGETS = {"nominal": lambda r, bc: r >= 90.0, "perturbed": lambda r, bc: r >= bc + 20,
           "shifted-perturbed": lambda r, bc: r >= bc + 20, "push": lambda r, bc: r >= bc}


def targets_met(rates: dict[str, float], bc: dict[str, float] | None) -> str:
    """How many targets the rates meet, or '-' when the reference row is not BC alone."""
    return "-" if bc is None else str(sum(test(rates[c], bc[c]) for c, test in TARGETS.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4], help="evaluation seeds (100 episodes each)")
    ap.add_argument("--rows", nargs="+", required=True, help="paired_cells.py's rows, one per density seed")
    ap.add_argument("--against", nargs="+", default=["bc"], help="paired_cells.py's reference row: one, or one per row")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    if len(a.against) not in (1, len(a.rows)):
        raise SystemExit(f"--against takes one row or one per row ({len(a.rows)}); got {len(a.against)}")
    against = dict(zip(a.rows, a.against * len(a.rows) if len(a.against) == 1 else a.against))
    rows = {d: {c: pair_cell(a.results, a.seeds, c, d, against[d]) for c in CELLS} for d in a.rows}
    refs = {d: {c: 100 * rows[d][c]["rate_A"]["rate"] for c in CELLS} for d in a.rows}
    ref = {c: float(np.mean([refs[d][c] for d in a.rows])) for c in CELLS}  # one row: the same episodes for all
    print(f"evaluation seeds {a.seeds}: % (paired against {' '.join(a.against)}: points, McNemar p)")
    print("| row | " + " | ".join(CELLS) + " | sum | targets met |")
    print("|" + "---|" * (len(CELLS) + 3))
    label = a.against[0] if len(a.against) == 1 else f"mean of the {len(a.against)} references"
    print(f"| {label} | " + " | ".join(f"{ref[c]:.1f}" for c in CELLS) + f" | {sum(ref.values()):.1f} | |")
    # targets are against BC alone: one BC for all rows, or each row's own (bc-seedS: a BC of another training seed)
    bc_alone = all(x == "bc" or BC_SEED_ROWS.get(x, (0, ""))[1] == "bc" for x in a.against)
    bc = ref if bc_alone else None
    for d, cells in rows.items():
        r = {c: 100 * cells[c]["rate_B"]["rate"] for c in CELLS}
        print(f"| {d} | " + " | ".join(f"{r[c]:.1f} ({r[c] - refs[d][c]:+.1f}, p {cells[c]['mcnemar_p']:.2g})" for c in CELLS)
              + f" | {sum(r.values()):.1f} | {targets_met(r, refs[d] if bc_alone else None)} |")
    mean = {c: float(np.mean([100 * rows[d][c]["rate_B"]["rate"] for d in a.rows])) for c in CELLS}
    low = {c: float(np.min([100 * rows[d][c]["rate_B"]["rate"] for d in a.rows])) for c in CELLS}
    print(f"| mean of {len(a.rows)} | " + " | ".join(f"{mean[c]:.1f} ({mean[c] - ref[c]:+.1f})" for c in CELLS)
          + f" | {sum(mean.values()):.1f} | {targets_met(mean, bc)} |")
    print("| lowest row | " + " | ".join(f"{low[c]:.1f}" for c in CELLS) + " | | |")
    write_json(a.out, {"seeds": a.seeds, "against": against,
                       "reference": ref, "mean": mean, "lowest": low, "targets_met_by_mean": None if bc is None else [c for c, t in TARGETS.items() if t(mean[c], bc[c])],
                       "rows": {d: cells for d, cells in rows.items()}})


if __name__ == "__main__":
    main()
