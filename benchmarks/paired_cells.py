"""BC against BC+R on the same episodes, in every cell of the tables: who solved what, and what the gate did.

    python benchmarks/paired_cells.py --results results --seeds 0 1 2 --row linear --tag amd-avx2
    python benchmarks/paired_cells.py --results results --seeds 0 1 2 --row tangent --tag amd-avx2
    python benchmarks/paired_cells.py --results results --seeds 0 1 2 --row tangent-persist3 --against tangent --tag amd-avx2
    python benchmarks/paired_cells.py --results results --seeds 0 1 2 3 4 --against linear --row carry --tag amd-avx2

Reads the eval JSONLs of a `b2m reproduce` folder (seed 0: ``<results>/evals``), of
`benchmarks/blend_variants.sh` on it (``<results>/blend``), of `benchmarks/eps_quantile.py` (its q = 0.02
rows, the default calibration, for seeds that blend_variants.sh did not run) and of
`benchmarks/explore_carry.sh` (the ``carry*`` rows: BC+R on the encoder trained on D' with carries; the
``default-sS`` rows: its control, the default D' with encoder training seed S; ``default-sS-eq``: the same with
its checkpoint picked on the valid equivariance residual; ``-w200``: its lr warmed up over 200 steps) and of
`benchmarks/density_warmup.sh` (``density-dD-wW[-tangent]``: the density trained with seed D and W warmup steps)
and `benchmarks/density_hidden.sh` (``density-dD-h64[-tangent][-p3-r1][-tangent-p3-r3]``; ``density-dD-h16[-tangent-p3-r3]``)
and `benchmarks/swap_recovery.sh` (``swap[-dD-h16][-tangent-p3-r3]``: this folder's BCs, another folder's encoder and
densities) and `benchmarks/bc_seed_cells.sh` (``bc-seedS[-linear | -debounced]``: a BC of training seed S) and
`benchmarks/time_limit.sh` (``time-limit-tT[-tangent-p3-rR]``: perturbed cells with a T-step time limit). All
rows ran the same env seeds, so each episode pairs up. For each cell it splits the episodes four ways (both
solved, only the reference row (``--against``, BC by default), only ``--row``, neither), gives the exact
McNemar p of the split, and for each group the gate's lowest ``rho_bar`` in ``--row``'s episode: a group
whose lowest gate sits well below 0.5 is one where recovery took over for a while. Nominal episodes lost
that way are false alarms of the gate.
Writes ``benchmarks/results/paired-<row>[-vs-<against>]-<tag>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from b2m.evaluate.rollout import mcnemar_p, wilson
from b2m.models.checkpoint import write_json, write_text

# cell label -> (task, file stem in <results>/evals, success key, BC run of explore_carry.sh, its condition)
CELLS = {
    "nominal": ("pick-and-drop", "pick-and-drop-nominal", "drop_success", "bc-pick-and-drop", "nominal"),
    "perturbed": ("pick-and-drop", "pick-and-drop-perturbed", "drop_success", "bc-pick-and-drop", "perturbed"),
    "shifted-nominal": ("pick-and-drop", "pick-and-drop-shifted-nominal", "drop_success", "bc-pick-and-drop-shift1",
                        "nominal"),
    "shifted-perturbed": ("pick-and-drop", "pick-and-drop-shifted-perturbed", "drop_success",
                          "bc-pick-and-drop-shift1", "perturbed"),
    "push": ("push", "push-nominal", "success", "bc-push", "nominal"),
}
# row -> (suffix of the seed-0 file in evals/, suffix in blend/, suffix in eps-quantile/); None: not there
ROWS = {"bc": ("BC", "bc", "bc"), "linear": ("BCpR", "linear", "q0.02"),
        "tangent": ("BCpR-tangent", "tangent", None), "persist3": ("BCpR-persist", "linear-p3", None),
        "tangent-persist3": (None, "tangent-p3", None),  # both b2m variants: PERSIST=3 BLENDS=tangent blend_variants.sh
        # RELEASE=3 PERSIST=3 BLENDS="linear tangent" blend_variants.sh: the gate debounced on both edges
        "persist3-release3": (None, "linear-p3-r3", None),
        "tangent-persist3-release3": ("BCpR-debounced", "tangent-p3-r3", None)}  # the reproduction's BC+R debounced
# PERSIST=K RELEASE=R BLENDS=tangent blend_variants.sh: the other windows of the debounced gate (2026-12-24)
ROWS |= {f"tangent-persist{k}-release{r}": (None, f"tangent-p{k}-r{r}", None)
         for k, r in ((3, 2), (3, 5), (3, 8), (2, 3), (5, 3))}
# row -> (folder under <results>, suffix) of explore_carry.sh's files; -sS: its encoder with training seed S
# (ENC_SEED=S); default-sS: the control, the default D' with encoder seed S (P=0); -eq: its checkpoint picked on
# the valid equivariance residual (SELECT=equivariance); -w200: its lr warmed up over 200 steps (WARMUP=200)
CARRY_ROWS = {f"{d}{s}{r}": (f"explore-{d}{s}", suffix)
              for d, seeds in (("carry", ("", "-s1", "-s2")), ("default", ("-s1", "-s2", "-s2-eq", "-s3-eq", "-eq-w200", "-s1-eq-w200", "-s2-eq-w200")))
              for s in seeds for r, suffix in (("", ""), ("-tangent", "-tangent"), ("-persist3", "-p3"))}
# density-dD-wW: benchmarks/density_warmup.sh's densities (training seed D, W warmup steps) on the reproduction's encoder
CARRY_ROWS |= {f"density-d{d}-w{w}{r}": ("density-warmup", f"-d{d}-w{w}{r}")
               for d in (0, 1, 2) for w in (0, 200) for r in ("", "-tangent")}
# density-dD-hH: benchmarks/density_hidden.sh's (training seed D, H units in the FC after the o_0 trunk);
# -p3-r1: PERSIST=3; -tangent-p3-r3: BLEND=tangent PERSIST=3 RELEASE=3
CARRY_ROWS |= {f"density-d{d}-h64{r}": ("density-hidden", f"-d{d}-h64{r}") for d in range(5)
               for r in ("", "-tangent", "-p3-r1", "-tangent-p3-r3")}
# density-dD-h16[-tangent-p3-r3]: the paper's width through the same script, the control of the 64-unit rows
CARRY_ROWS |= {f"density-d{d}-h16{r}": ("density-hidden", f"-d{d}-h16{r}") for d in range(5) for r in ("", "-tangent-p3-r3")}
# swap[-dD-h16][-tangent-p3-r3]: benchmarks/swap_recovery.sh's, this folder's BCs behind another folder's encoder
# and densities (-dD-h16: its densities of training seed D, DENSITY_SUFFIX=-dD-h16)
CARRY_ROWS |= {f"swap{d}{r}": ("swap", f"{d}{r}") for d in ("", "-d0-h16", "-d1-h16", "-d2-h16")
               for r in ("", "-tangent-p3-r3")}
# time-limit-tT[-tangent-p3-rR]: benchmarks/time_limit.sh's perturbed cells with a time limit of T steps (BC alone,
# and the tangent blend behind persist 3 and release R)
CARRY_ROWS |= {f"time-limit-t{t}{r}": ("time-limit", f"-t{t}{r}") for t in (120,)
               for r in ("", "-tangent-p3-r3", "-tangent-p3-r5", "-tangent-p3-r8")}
# bc-seedS[-linear|-debounced]: benchmarks/bc_seed_cells.sh's BC of training seed S, alone and behind this folder's
# encoder and density: in each cell the BC that cell's row of the tables uses (pick-and-drop, shifted-action with
# SHIFT=1, push with TASK=push), trained with seed S
BC_SEED_ROWS = {f"bc-seed{k}{r}": (k, m) for k in range(3)
                for r, m in (("", "bc"), ("-linear", "bcr-linear"), ("-debounced", "bcr-debounced"))}
BC_SEED_PREFIX = {"bc-pick-and-drop": "", "bc-pick-and-drop-shift1": "shift1-", "bc-push": "push-"}  # its file names
GROUPS = ("both", "only A", "only B", "neither")


def jsonl(results: Path, seed: int, cell: str, row: str) -> Path:
    """The JSONL of one row in one cell and evaluation seed: the first of its places that exists."""
    _, stem, _, carry_bc, condition = CELLS[cell]
    if row in BC_SEED_ROWS:
        k, m = BC_SEED_ROWS[row]
        return results / "bc-seeds" / f"{BC_SEED_PREFIX[carry_bc]}bc{k}-s{seed}-{condition}-{m}.jsonl"
    if row in CARRY_ROWS:
        folder, suffix = CARRY_ROWS[row]
        if folder == "time-limit" and condition != "perturbed":
            raise SystemExit(f"row {row} has the perturbed cells only, not {cell}: pass --cells perturbed shifted-perturbed")
        return results / folder / f"s{seed}-{carry_bc}-{condition}{suffix}.jsonl"
    evals, blend, eps = ROWS[row]
    places = [results / "evals" / f"{stem}-{evals}.jsonl"] if seed == 0 and evals is not None else []
    places.append(results / "blend" / f"s{seed}-{cell}-{blend}.jsonl")
    if eps is not None:
        places.append(results / "eps-quantile" / f"{cell}-{eps}-s{seed}.jsonl")
    return next((p for p in places if p.exists()), places[0])


def read(path: Path) -> list[dict]:
    if not path.exists():
        raise SystemExit(f"{path} is missing: run `b2m reproduce` (seed 0), benchmarks/blend_variants.sh, "
                         "eps_quantile.py, explore_carry.sh or the script that writes its folder (other seeds and "
                         "rows; bc-seeds/: bc_seed_cells.sh, with TASK=push or SHIFT=1 for those cells) first")
    return [json.loads(line) for line in path.read_text().splitlines()]


def episodes(results: Path, seeds: list[int], cell: str, row: str) -> list[dict]:
    """One row's episodes in one cell, over the evaluation seeds in order."""
    return [e for s in seeds for e in read(jsonl(results, s, cell, row))]


def pair_cell(results: Path, seeds: list[int], cell: str, row: str, against: str = "bc") -> dict:
    key = CELLS[cell][2]
    groups: dict[str, list[dict]] = {g: [] for g in GROUPS}
    for s in seeds:
        a_path, r_path = jsonl(results, s, cell, against), jsonl(results, s, cell, row)
        a_eps, r = read(a_path), read(r_path)
        if [e["seed"] for e in a_eps] != [e["seed"] for e in r]:
            raise SystemExit(f"{a_path} and {r_path} ran other episodes: they cannot be paired")
        for a, b in zip(a_eps, r):
            g = {(True, True): "both", (True, False): "only A", (False, True): "only B",
                 (False, False): "neither"}[bool(a[key]), bool(b[key])]
            groups[g].append(b)
    out = {"cell": cell, "task": CELLS[cell][0], "episodes": sum(map(len, groups.values())),
           "mcnemar_p": mcnemar_p(len(groups["only B"]), len(groups["only A"]))}
    for side, solved in (("A", ("both", "only A")), ("B", ("both", "only B"))):
        k = sum(len(groups[g]) for g in solved)
        out[f"rate_{side}"] = {"successes": k, "rate": k / out["episodes"], "ci95": list(wilson(k, out["episodes"]))}
    for g, eps in groups.items():
        low = np.array([e["rho_bar_min"] for e in eps if "rho_bar_min" in e])  # BC alone has no gate
        out[g] = {"episodes": len(eps),
                  "gate_min_median": float(np.median(low)) if len(low) else None,
                  "gate_below_half": float((low < 0.5).mean()) if len(low) else None}
    return out


def table(cells: list[dict], row: str, seeds: list[int], against: str = "bc") -> list[str]:
    a_name, b_name = ("BC", f"BC+R {row}") if against == "bc" else (against, row)
    heads = ["both", f"only {a_name}", f"only {b_name}", "neither"]
    lines = [f"{a_name} against {b_name}, the same episodes, evaluation seeds {seeds}. Each group: episodes; "
             f"the median over them of the lowest `rho_bar` of {b_name}'s episode; the share of them in which "
             "it fell below 0.5 (recovery in charge).", "",
             "| cell | episodes | " + f"{a_name} % | {b_name} % | " + " | ".join(heads) +
             f" | {b_name} - {a_name} | McNemar p |", "|---" * 10 + "|"]
    for c in cells:
        parts = [f"{c[g]['episodes']}" + ("" if c[g]["gate_min_median"] is None else
                 f" ({c[g]['gate_min_median']:.2f}; {100 * c[g]['gate_below_half']:.0f}%)") for g in GROUPS]
        diff = 100 * (c["only B"]["episodes"] - c["only A"]["episodes"]) / c["episodes"]
        rates = [f"{100 * r['rate']:.1f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"
                 for r in (c["rate_A"], c["rate_B"])]
        lines.append(f"| {c['cell']} | {c['episodes']} | " + " | ".join(rates + parts) + f" | {diff:+.1f} | {c['mcnemar_p']:.2g} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    rows = sorted(ROWS) + sorted(CARRY_ROWS) + sorted(BC_SEED_ROWS)
    ap.add_argument("--row", choices=rows, default="linear")
    ap.add_argument("--against", choices=rows, default="bc", help="the reference row (A in the table)")
    ap.add_argument("--cells", nargs="+", choices=list(CELLS), default=list(CELLS))
    ap.add_argument("--tag", default="", help="appended to the output names (e.g. the machine)")
    a = ap.parse_args()
    if a.row == a.against:
        ap.error(f"--row and --against are both {a.row!r}: pick two different rows")
    cells = [pair_cell(a.results, a.seeds, c, a.row, a.against) for c in a.cells]
    lines = table(cells, a.row, a.seeds, a.against)
    print("\n".join(lines))
    name = f"paired-{a.row}" + ("" if a.against == "bc" else f"-vs-{a.against}") + (f"-{a.tag}" if a.tag else "")
    out = Path("benchmarks/results") / name
    write_json(out.with_suffix(".json"), {"results": str(a.results), "seeds": a.seeds, "row": a.row,
                                          "against": a.against, "cells": cells})
    write_text(out.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {out}.json and .md")


if __name__ == "__main__":
    main()
