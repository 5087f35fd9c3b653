"""Which side each first close comes in from, and what comes of it: the lining-up prediction in closed loop.

    python benchmarks/approach_side.py --out benchmarks/results/approach-side-amd-avx2 \
        --rows "BC=benchmarks/results/failures-bc-pick-and-drop-bc-perturbed-seed[0-2]-amd-avx2-side.json" \
               "BC+R debounced=benchmarks/results/failures-bc-pick-and-drop-bcr-perturbed-seed[0-2]-tangent-p3-r3-amd-avx2-side.json"

Reads the episodes of `failure_modes.py` outputs (each row: a glob of files, e.g. one per evaluation seed,
pooled) and splits the episodes that close at all by ``approach_angle_deg``: the cylinder-to-tip direction at the
tip's last step 4 cm or more away before its first close, against that direction at the episode's first step (the
way the demonstrations come in). Below ``--start-side-deg`` (60, as in the open-loop probe of
`descent_probe.py`) a close comes "from the start side". For each side: closes, grasps, drops, the median
horizontal offset from the cylinder at the close and the median step of the close; and the same for the closes
before ``--before-step``, so that sides are compared at the same time left for the carry. A second table gives
drops per close in bins of the angle (``--angle-bins``, degrees; ``--signed``: of the signed angle, positive
counter-clockwise seen from above, from the start's side). ``--fan DATA`` adds a third: the closes whose world
direction lies inside, or outside, the range of world directions the train demonstrations of DATA come in from
(read the same way), to tell "this episode's own way in" from "a way in that some demonstration used".
Writes ``--out`` .json and .md.
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

import numpy as np

from b2m.data import open_dataset
from b2m.models.checkpoint import write_json, write_text
from failure_modes import APPROACH_R, approach_index


def side_stats(eps: list[dict]) -> dict:
    return {"closes": len(eps), "grasp": sum(bool(e["grasp"]) for e in eps), "drop": sum(bool(e["drop"]) for e in eps),
            "close_offset_xy_cm_median": float(np.median([e["close_offset_xy_cm"] for e in eps])) if eps else None,
            "first_close_step_median": float(np.median([e["first_close_step"] for e in eps])) if eps else None}


def demo_fan(data: Path) -> dict:
    """The world directions the train demonstrations come in from, read as ``failure_modes.py`` reads a close
    (:func:`approach_index` up to the first close command).
    Angles are taken about their circular mean, so that a fan across +-180 degrees is not split."""
    with open_dataset(data) as ds:
        angles = []
        for ep in ds.iter_episodes(ds.train):
            closes = np.flatnonzero(ep.actions[:, 3] >= 0.5)
            if not len(closes):
                continue
            rel = (ep.ee_pos - ep.object_pos)[: closes[0] + 1, :2]  # (T, 2), up to the first close
            k = approach_index(rel)
            if k is not None:
                angles.append(np.arctan2(rel[k, 1], rel[k, 0]))
    if not angles:
        raise SystemExit(f"{data}: no train demonstration closes {100 * APPROACH_R:g} cm or more from where it came in")
    mean = float(np.angle(np.mean(np.exp(1j * np.array(angles)))))
    off = np.angle(np.exp(1j * (np.array(angles) - mean)))
    return {"data": str(data), "demonstrations": len(angles), "mean_deg": float(np.degrees(mean)),
            "min_deg": float(np.degrees(mean + off.min())), "max_deg": float(np.degrees(mean + off.max()))}


def in_fan(world_deg: float, fan: dict) -> bool:
    off = np.degrees(np.angle(np.exp(1j * np.radians(world_deg - fan["mean_deg"]))))
    return fan["min_deg"] - fan["mean_deg"] <= off <= fan["max_deg"] - fan["mean_deg"]


def cell(s: dict) -> str:
    if not s["closes"]:
        return "0 | - | - | - | -"
    return (f"{s['closes']} | {s['grasp']} ({100 * s['grasp'] / s['closes']:.0f}%) | {s['drop']} "
            f"({100 * s['drop'] / s['closes']:.0f}%) | {s['close_offset_xy_cm_median']:.2f} | "
            f"{s['first_close_step_median']:g}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", nargs="+", required=True, metavar="NAME=GLOB", help="a row name and its files")
    ap.add_argument("--start-side-deg", type=float, default=60.0)
    ap.add_argument("--before-step", type=int, default=75)
    ap.add_argument("--angle-bins", type=float, nargs="+", default=None,
                    help="edges of the angle bins of the second table (degrees; default 0 30 60 90 120 180, and "
                         "-180 -120 -60 -30 0 30 60 120 180 with --signed)")
    ap.add_argument("--signed", action="store_true",
                    help="bin the second table by approach_angle_signed_deg (positive: counter-clockwise seen from "
                         "above, from the start's side), which failure_modes.py records since 2026-12-25")
    ap.add_argument("--fan", type=Path, default=None, metavar="DATA",
                    help="a demonstrations file: also split the closes by whether their world direction "
                         "(approach_world_deg) lies inside the range its train demonstrations come in from")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    rows, lines = [], []
    fan = demo_fan(a.fan) if a.fan is not None else None
    head = ("| row | episodes | side | closes | grasp | drop | close offset, median (cm) | close step, median | "
            f"closes before step {a.before_step} | grasp | drop | offset (cm) | step |")
    lines += [head, "|" + "---|" * (head.count("|") - 1)]
    for spec in a.rows:
        if "=" not in spec:
            raise SystemExit(f"--rows {spec!r}: expected NAME=GLOB, e.g. \"BC=benchmarks/results/failures-...-seed[0-2]-....json\"")
        name, pattern = spec.split("=", 1)
        files = sorted(glob.glob(pattern))
        if not files:
            raise SystemExit(f"{name}: no file matches {pattern}; run benchmarks/failure_modes.py first")
        eps = [e for f in files for e in json.loads(Path(f).read_text())["episodes"]]
        closing = [e for e in eps if "approach_angle_deg" in e]
        sides = {"start side": [e for e in closing if e["approach_angle_deg"] < a.start_side_deg],
                 "other sides": [e for e in closing if e["approach_angle_deg"] >= a.start_side_deg]}
        row = {"row": name, "files": files, "episodes": len(eps), "drops": sum(bool(e["drop"]) for e in eps),
               "sides": {k: {"all": side_stats(v), f"before_step_{a.before_step}":
                             side_stats([e for e in v if e["first_close_step"] < a.before_step])}
                         for k, v in sides.items()}}
        key = "approach_angle_signed_deg" if a.signed else "approach_angle_deg"
        if any(key not in e for e in closing):
            raise SystemExit(f"{name}: some episodes have no {key}; rerun benchmarks/failure_modes.py for them")
        edges = list(a.angle_bins or ([-180, -120, -60, -30, 0, 30, 60, 120, 180] if a.signed else
                                      [0, 30, 60, 90, 120, 180]))
        row["by_angle"] = {f"{lo:g} to {hi:g}": {"closes": len(g), "drop": sum(bool(e["drop"]) for e in g)}
                           for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:]))
                           for g in [[e for e in closing if lo <= e[key] < hi or (i == len(edges) - 2 and e[key] == hi)]]}
        if fan is not None:
            if any("approach_world_deg" not in e for e in closing):
                raise SystemExit(f"{name}: some episodes have no approach_world_deg; rerun benchmarks/failure_modes.py")
            row["fan"] = {k: side_stats([e for e in closing if in_fan(e["approach_world_deg"], fan) == inside])
                          for k, inside in (("inside", True), ("outside", False))}
        rows.append(row)
        for k, v in row["sides"].items():
            lines.append(f"| {name} | {len(eps)} | {k} | {cell(v['all'])} | {cell(v[f'before_step_{a.before_step}'])} |")
            print(lines[-1])
    bins = list(rows[0]["by_angle"])
    lines += ["", "Drops per close, by the " + ("signed " if a.signed else "") + "angle (degrees) the close came in at:", "",
              "| row | " + " | ".join(bins) + " |", "|---|" + "---|" * len(bins)]
    for row in rows:
        lines.append(f"| {row['row']} | " + " | ".join(f"{v['drop']} of {v['closes']}" for v in row["by_angle"].values())
                     + " |")
        print(lines[-1])
    if fan is not None:
        lines += ["", f"Inside / outside the world directions the {fan['demonstrations']} train demonstrations of "
                  f"{fan['data']} come in from ({fan['min_deg']:.1f} to {fan['max_deg']:.1f} degrees from +x):", "",
                  "| row | inside: closes | drop | outside: closes | drop |", "|---|---|---|---|---|"]
        for row in rows:
            i, o = row["fan"]["inside"], row["fan"]["outside"]
            lines.append(f"| {row['row']} | {i['closes']} | {i['drop']} | {o['closes']} | {o['drop']} |")
            print(lines[-1])
    write_json(a.out.with_suffix(".json"), {"start_side_deg": a.start_side_deg, "before_step": a.before_step,
                                            "signed": a.signed, "fan": fan, "rows": rows})
    write_text(a.out.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {a.out.with_suffix('.json')} and .md")


if __name__ == "__main__":
    main()
