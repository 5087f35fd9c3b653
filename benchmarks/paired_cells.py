"""BC against BC+R on the same episodes, in every cell of the tables: who solved what, and what the gate did.

    python benchmarks/paired_cells.py --results results --seeds 0 1 2 --row linear --tag amd-avx2
    python benchmarks/paired_cells.py --results results --seeds 0 1 2 --row tangent --tag amd-avx2

Reads the eval JSONLs of a `b2m reproduce` folder (seed 0: ``<results>/evals``) and of
`benchmarks/blend_variants.sh` on it (other seeds: ``<results>/blend``); BC and BC+R ran the same env
seeds, so each episode pairs up. For each cell it splits the episodes four ways (both solved, only BC,
only BC+R, neither), gives the exact McNemar p of the split, and for each group the gate's lowest
``rho_bar`` in the episode: a group whose lowest gate sits well below 0.5 is one where recovery took
over for a while. Nominal episodes lost that way are false alarms of the gate.
Writes ``benchmarks/results/paired-<row>-<tag>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from b2m.evaluate.rollout import mcnemar_p
from b2m.models.checkpoint import write_json, write_text

# cell label -> (task, file stem in <results>/evals, success key)
CELLS = {
    "nominal": ("pick-and-drop", "pick-and-drop-nominal", "drop_success"),
    "perturbed": ("pick-and-drop", "pick-and-drop-perturbed", "drop_success"),
    "shifted-nominal": ("pick-and-drop", "pick-and-drop-shifted-nominal", "drop_success"),
    "shifted-perturbed": ("pick-and-drop", "pick-and-drop-shifted-perturbed", "drop_success"),
    "push": ("push", "push-nominal", "success"),
}
# row -> (suffix of the seed-0 file in evals/, suffix of the other seeds' files in blend/)
ROWS = {"linear": ("BCpR", "linear"), "tangent": ("BCpR-tangent", "tangent"), "persist3": ("BCpR-persist", "linear-p3")}
GROUPS = ("both", "only BC", "only BC+R", "neither")


def files(results: Path, seed: int, cell: str, row: str) -> tuple[Path, Path]:
    """The BC and the BC+R JSONL of one cell and evaluation seed."""
    if seed == 0:
        stem = results / "evals" / CELLS[cell][1]
        return Path(f"{stem}-BC.jsonl"), Path(f"{stem}-{ROWS[row][0]}.jsonl")
    stem = results / "blend" / f"s{seed}-{cell}"
    return Path(f"{stem}-bc.jsonl"), Path(f"{stem}-{ROWS[row][1]}.jsonl")


def read(path: Path) -> list[dict]:
    if not path.exists():
        raise SystemExit(f"{path} is missing: run `b2m reproduce` (seed 0) or benchmarks/blend_variants.sh "
                         "(other seeds) for this row first")
    return [json.loads(line) for line in path.read_text().splitlines()]


def pair_cell(results: Path, seeds: list[int], cell: str, row: str) -> dict:
    key = CELLS[cell][2]
    groups: dict[str, list[dict]] = {g: [] for g in GROUPS}
    for s in seeds:
        bc_path, r_path = files(results, s, cell, row)
        bc, r = read(bc_path), read(r_path)
        if [e["seed"] for e in bc] != [e["seed"] for e in r]:
            raise SystemExit(f"{bc_path} and {r_path} ran other episodes: they cannot be paired")
        for a, b in zip(bc, r):
            g = {(True, True): "both", (True, False): "only BC", (False, True): "only BC+R",
                 (False, False): "neither"}[bool(a[key]), bool(b[key])]
            groups[g].append(b)
    out = {"cell": cell, "task": CELLS[cell][0], "episodes": sum(map(len, groups.values())),
           "mcnemar_p": mcnemar_p(len(groups["only BC+R"]), len(groups["only BC"]))}
    for g, eps in groups.items():
        low = np.array([e["rho_bar_min"] for e in eps])
        out[g] = {"episodes": len(eps),
                  "gate_min_median": float(np.median(low)) if len(low) else None,
                  "gate_below_half": float((low < 0.5).mean()) if len(low) else None}
    return out


def table(cells: list[dict], row: str, seeds: list[int]) -> list[str]:
    lines = [f"BC against BC+R {row}, the same episodes, evaluation seeds {seeds}. Each group: episodes; "
             "the median over them of the lowest `rho_bar` of BC+R's episode; the share of them in which "
             "it fell below 0.5 (recovery in charge).", "",
             "| cell | episodes | " + " | ".join(GROUPS) + " | BC+R - BC | McNemar p |", "|---" * 8 + "|"]
    for c in cells:
        parts = [f"{c[g]['episodes']}" + ("" if c[g]["episodes"] == 0 else
                 f" ({c[g]['gate_min_median']:.2f}; {100 * c[g]['gate_below_half']:.0f}%)") for g in GROUPS]
        diff = 100 * (c["only BC+R"]["episodes"] - c["only BC"]["episodes"]) / c["episodes"]
        lines.append(f"| {c['cell']} | {c['episodes']} | " + " | ".join(parts) + f" | {diff:+.1f} | {c['mcnemar_p']:.2g} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--row", choices=sorted(ROWS), default="linear")
    ap.add_argument("--cells", nargs="+", choices=list(CELLS), default=list(CELLS))
    ap.add_argument("--tag", default="", help="appended to the output names (e.g. the machine)")
    a = ap.parse_args()
    cells = [pair_cell(a.results, a.seeds, c, a.row) for c in a.cells]
    lines = table(cells, a.row, a.seeds)
    print("\n".join(lines))
    name = f"paired-{a.row}" + (f"-{a.tag}" if a.tag else "")
    out = Path("benchmarks/results") / name
    write_json(out.with_suffix(".json"), {"results": str(a.results), "seeds": a.seeds, "row": a.row, "cells": cells})
    write_text(out.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {out}.json and .md")


if __name__ == "__main__":
    main()
