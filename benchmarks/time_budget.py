"""How many steps each BC needs, against the steps a perturbed episode leaves it: why a long release costs one BC.

    python benchmarks/time_budget.py --results results --seeds 0 1 2 3 4 \
        --out benchmarks/results/time-budget-amd-avx2-s0-4

Why: with `BC+R debounced`'s gate, a release window longer than 3 steps rescues more after the push with the
tables' BC and less with the shifted-action BC (benchmarks/blend_variants.sh, "How long to wait on each edge" in
docs/results.md). The perturbed protocol spends its first steps on the push and the pause, so a BC has only the
rest of the time limit to grasp and drop; every step recovery keeps is taken from that rest. This script reads
the eval JSONLs that paired_cells.py reads (same names and places) and gives, for each BC:
- at nominal, BC alone: its successful episodes' lengths, and the share of them longer than the steps a perturbed
  episode leaves (the task's time limit less the push and the pause, read from the perturbed cells' config);
- in the perturbed cell, for each ``--rows``: drops, grasps, episodes cut by the time limit, and those among them
  that had grasped (the drop lost to the clock), with the episodes' mean ``rho_bar``.
Writes ``OUT.json`` and ``OUT.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from b2m.envs import make_env
from b2m.models.checkpoint import write_json, write_text
from paired_cells import CARRY_ROWS, CELLS, ROWS, episodes, jsonl

# BC label -> (its nominal cell, its perturbed cell) in paired_cells.py's names
BCS = {"the tables' BC": ("nominal", "perturbed"), "shifted-action BC": ("shifted-nominal", "shifted-perturbed")}
DEFAULT_ROWS = ["bc", "tangent-persist3-release2", "tangent-persist3-release3", "tangent-persist3-release5",
                "tangent-persist3-release8"]


def steps_left(results: Path, seed: int, cell: str, row: str) -> tuple[int, int]:
    """(the time limit, the steps the perturbation leaves the policy), from the perturbed cell's config."""
    cfg = json.loads(jsonl(results, seed, cell, row).with_suffix(".json").read_text())["config"]
    p = cfg["perturbation"]
    if p["trigger"] != "step":
        raise SystemExit(f"{cell} ({row}) pushes on a {p['trigger']!r} trigger: its start is not fixed, so no step budget")
    env = make_env(CELLS[cell][0], max_episode_steps=cfg["max_episode_steps"])
    limit = env.max_steps
    env.close()
    return limit, limit - p["start_step"] - p["push_steps"] - p["pause_steps"]


def budget(results: Path, seeds: list[int], rows: list[str]) -> dict:
    out = {}
    for label, (nominal, perturbed) in BCS.items():
        limit, left = steps_left(results, seeds[0], perturbed, "bc")
        nom = episodes(results, seeds, nominal, "bc")
        lengths = np.array([e["length"] for e in nom if e["drop_success"]])
        entry = {"time_limit": limit, "steps_left_after_push": left, "nominal_bc": {
            "episodes": len(nom), "drops": int(len(lengths)), "length_mean": float(lengths.mean()),
            "length_median": float(np.median(lengths)), "length_p90": float(np.percentile(lengths, 90)),
            "longer_than_left": int((lengths > left).sum())}, "perturbed": {}}
        for row in rows:
            eps = episodes(results, seeds, perturbed, row)
            row_limit, row_left = steps_left(results, seeds[0], perturbed, row)  # time-limit-tT rows: T steps
            cut = [e for e in eps if e["length"] >= row_limit and not e["drop_success"]]
            gates = [e["rho_bar_mean"] for e in eps if "rho_bar_mean" in e]  # BC alone has no gate
            entry["perturbed"][row] = {
                "time_limit": row_limit, "steps_left_after_push": row_left, "episodes": len(eps), "drops": sum(bool(e["drop_success"]) for e in eps),
                "grasps": sum(bool(e["grasp_success"]) for e in eps), "cut_by_limit": len(cut),
                "grasped_but_cut": sum(bool(e["grasp_success"]) for e in cut),
                "rho_bar_mean": float(np.mean(gates)) if gates else None}
        out[label] = entry
    return out


def table(res: dict, seeds: list[int]) -> list[str]:
    lines = [f"Evaluation seeds {seeds}. Nominal, BC alone: the lengths of its successful episodes (steps), and how "
             "many take longer than a perturbed episode leaves after the push and the pause.", "",
             "| BC | time limit | steps left after the push | nominal drops | length mean | median | p90 | "
             "longer than the steps left |", "|---" * 8 + "|"]
    for label, e in res.items():
        n = e["nominal_bc"]
        lines.append(f"| {label} | {e['time_limit']} | {e['steps_left_after_push']} | {n['drops']} / {n['episodes']} | "
                     f"{n['length_mean']:.1f} | {n['length_median']:.0f} | {n['length_p90']:.0f} | "
                     f"{n['longer_than_left']} ({100 * n['longer_than_left'] / n['drops']:.1f}%) |")
    lines += ["", "Perturbed: episodes that dropped, grasped, were cut by the time limit without a drop, and of those "
              "the ones that had grasped; the episodes' mean `rho_bar` (1: BC in charge throughout).", "",
              "| BC | row | time limit | episodes | drop % | grasp % | cut by the limit % | grasped but cut % | mean rho_bar |",
              "|---" * 9 + "|"]
    for label, e in res.items():
        for row, p in e["perturbed"].items():
            pct = [100 * p[k] / p["episodes"] for k in ("drops", "grasps", "cut_by_limit", "grasped_but_cut")]
            gate = "-" if p["rho_bar_mean"] is None else f"{p['rho_bar_mean']:.3f}"
            lines.append(f"| {label} | {row} | {p['time_limit']} | {p['episodes']} | " + " | ".join(f"{x:.1f}" for x in pct) + f" | {gate} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--rows", nargs="+", choices=sorted(ROWS) + sorted(r for r in CARRY_ROWS if r.startswith("time-limit")),
                    default=DEFAULT_ROWS, help="rows of the perturbed cells (paired_cells.py's names)")
    ap.add_argument("--out", type=Path, required=True, help="writes OUT.json and OUT.md")
    a = ap.parse_args()
    res = budget(a.results, a.seeds, a.rows)
    lines = table(res, a.seeds)
    print("\n".join(lines))
    write_json(a.out.with_suffix(".json"), {"results": str(a.results), "seeds": a.seeds, "rows": a.rows, "bcs": res})
    write_text(a.out.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {a.out}.json and .md")


if __name__ == "__main__":
    main()
