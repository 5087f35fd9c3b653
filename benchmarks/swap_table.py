"""Two model sets crossed: each set's BCs behind its own and behind the other set's encoder and densities.

    python benchmarks/swap_table.py --sets results results-seed1 --seeds 7 8 9 \
        --out benchmarks/results/swap-recovery-seed0-seed1-amd-avx2-s7-9

Reads, for each of the two ``--sets`` (folders of `b2m reproduce`), its own rows (BC alone, the paper's method,
`BC+R debounced`: the ``blend/`` cells of `benchmarks/held_out_seeds.sh`) and its BCs behind the other set's
encoder and densities (the ``swap/`` cells of `benchmarks/swap_recovery.sh SET OTHER`). All cells ran the same env
seeds, so every pair of rows is compared episode by episode (McNemar p), across folders too. Why: the two sets
differ in every part, and the rescue of one is a fraction of the other's; crossing them says how much of the gap
goes with the BC (the policy recovery hands back to) and how much with the encoder and densities (where recovery
takes the gripper). Besides the success rates it counts, in the perturbed cells, how many episodes grasped the
cylinder and how many of those dropped it in the bin. Writes ``OUT.json`` and ``OUT.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from b2m.evaluate.rollout import mcnemar_p
from b2m.models.checkpoint import write_json, write_text
from paired_cells import CELLS, episodes

# row label -> (own row, swapped row) in paired_cells.py's names
ROWS = {"the paper's method": ("linear", "swap"), "BC+R debounced": ("tangent-persist3-release3", "swap-tangent-p3-r3")}


def paired(a: list[dict], b: list[dict], key: str) -> tuple[float, float]:
    """(B - A in points, McNemar p) over the same episodes."""
    if [e["seed"] for e in a] != [e["seed"] for e in b]:
        raise SystemExit("two rows ran other episodes: they cannot be paired")
    only_a = sum(bool(x[key]) and not y[key] for x, y in zip(a, b))
    only_b = sum(bool(y[key]) and not x[key] for x, y in zip(a, b))
    return 100 * (only_b - only_a) / len(a), mcnemar_p(only_a, only_b)


def rate(eps: list[dict], key: str) -> float:
    return 100 * sum(bool(e[key]) for e in eps) / len(eps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=Path, nargs=2, required=True, help="two `b2m reproduce` folders")
    ap.add_argument("--seeds", type=int, nargs="+", default=[7, 8, 9])
    ap.add_argument("--out", type=Path, required=True, help="output path without suffix")
    a = ap.parse_args()
    sets = list(a.sets)
    # (BC set, recovery set or None for BC alone, row label) -> cell -> episodes
    runs: dict[tuple[str, str | None, str], dict[str, list[dict]]] = {}
    for i, bc_set in enumerate(sets):
        other = sets[1 - i]
        runs[(str(bc_set), None, "BC alone")] = {c: episodes(bc_set, a.seeds, c, "bc") for c in CELLS}
        for label, (own, swap) in ROWS.items():
            runs[(str(bc_set), str(bc_set), label)] = {c: episodes(bc_set, a.seeds, c, own) for c in CELLS}
            runs[(str(bc_set), str(other), label)] = {c: episodes(bc_set, a.seeds, c, swap) for c in CELLS}
    out: dict = {"seeds": a.seeds, "sets": [str(s) for s in sets], "rows": []}
    lines = [f"Evaluation seeds {a.seeds}, {len(next(iter(runs.values()))['nominal'])} episodes a cell. Drop % "
             "(push: complete %); in brackets the paired difference against the same BCs alone (points, McNemar p). "
             "Perturbed: grasped %, and of those dropped %.", "",
             "| BCs of | encoder and densities of | row | nominal | perturbed | shifted nominal | shifted + perturbed "
             "| push | sum | perturbed: grasped; dropped of grasped |", "|---" * 10 + "|"]
    for (bc_set, rec_set, label), cells in runs.items():
        bc = runs[(bc_set, None, "BC alone")]
        row = {"bcs": bc_set, "recovery": rec_set, "row": label, "cells": {}}
        parts = []
        for c, (_, _, key, _, _) in CELLS.items():
            r = rate(cells[c], key)
            d, p = paired(bc[c], cells[c], key) if rec_set else (0.0, 1.0)
            row["cells"][c] = {"rate": r, "vs_bc": d, "vs_bc_p": p}
            parts.append(f"{r:.1f}" + (f" ({d:+.1f}, p {p:.2g})" if rec_set else ""))
        grasped = [e for e in cells["perturbed"] if e["grasp_success"]]
        row["perturbed_grasped"] = 100 * len(grasped) / len(cells["perturbed"])
        row["perturbed_dropped_of_grasped"] = rate(grasped, "drop_success") if grasped else None
        row["sum"] = sum(v["rate"] for v in row["cells"].values())
        dg = "-" if not grasped else f"{row['perturbed_dropped_of_grasped']:.1f}"
        lines.append(f"| {bc_set} | {rec_set or '-'} | {label} | " + " | ".join(parts)
                     + f" | {row['sum']:.1f} | {row['perturbed_grasped']:.1f}; {dg} |")
        out["rows"].append(row)
    # what moving one part does, the other held: the same episodes, so paired across folders too
    lines += ["", "One part changed, the other held (points, McNemar p):", "",
              "| change | row | " + " | ".join(CELLS) + " | sum |", "|---" * (len(CELLS) + 3) + "|"]
    out["changes"] = []
    for label in ROWS:
        for i, held in enumerate(sets):
            other = str(sets[1 - i])
            own = (str(held), str(held), label)
            for what, b_key in ((f"recovery {held} -> {other}, BCs of {held}", (str(held), other, label)),
                                (f"BCs {held} -> {other}, recovery of {held}", (other, str(held), label))):
                diffs = {c: paired(runs[own][c], runs[b_key][c], CELLS[c][2]) for c in CELLS}
                total = sum(d for d, _ in diffs.values())
                lines.append(f"| {what} | {label} | " + " | ".join(f"{d:+.1f} (p {p:.2g})" for d, p in diffs.values())
                             + f" | {total:+.1f} |")
                out["changes"].append({"change": what, "row": label,
                                       "cells": {c: {"diff": d, "p": p} for c, (d, p) in diffs.items()}, "sum": total})
    print("\n".join(lines))
    write_json(a.out.with_suffix(".json"), out)
    write_text(a.out.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {a.out}.json and .md")


if __name__ == "__main__":
    main()
