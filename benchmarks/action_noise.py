"""Recovery under actuation noise: success of BC, BC+R and the demonstrator against the std of noise on every step.

    python benchmarks/action_noise.py --results results --noise 0 0.005 0.01 0.02 --seeds 0 1 2

The paper perturbs once, with one 10 cm push. A real arm drifts a little at every step instead
(tracking error, backlash, a badly calibrated camera-to-base transform): b2m's condition
``b2m eval --action-noise SIGMA`` adds zero-mean Gaussian noise of std SIGMA metres to each axis of
every xyz step the policy (or the demonstrator) sends. The noise of step t depends only on
(seed, episode, t), so every row meets the same draws.

Each cell is one ``b2m eval`` (100 episodes, ``--condition nominal`` unless given) on the trained
runs of a ``b2m reproduce`` folder, for each task, each noise level, each row and each evaluation
seed; the cells are pooled over the seeds with a 95% Wilson interval. A cell whose eval JSON already
holds the same config, and is newer than its BC run's config.json (which a recalibration rewrites), is read, not
rerun (``--force`` reruns it), so an interrupted sweep resumes. At noise 0 and seed 0 the
cells are the tables' (the same configs). Rows: BC alone, BC+R (the paper's method: linear blend,
the authors' gate), BC+R with b2m's gate window (``--gate-persist 3``), BC+R with b2m's tangent
blend, and the scripted demonstrator. Eval JSONs go to ``<results>/action-noise/``; the pooled
table and plot to ``benchmarks/results/action-noise[-perturbed][-POLICY][-DENSITY].{json,md,png}``.

    python benchmarks/action_noise.py --results results --tasks pick-and-drop --policy bc-pick-and-drop-inject1cm

evaluates another BC run of the one task given instead, e.g. one trained on ``b2m collect demos --inject-noise``
data (DART), with the same encoder and density; ``--density density-pick-and-drop-inject1cm`` swaps the
density too (one trained on that BC's data, say), and names the BC+R cells and the outputs after it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from b2m.config import EvalConfig, to_json_dict
from b2m.evaluate.rollout import EvalPool, evaluate, mcnemar_p, wilson
from b2m.models.checkpoint import write_json

TASKS = {"pick-and-drop": ("bc-pick-and-drop", "density-pick-and-drop", "drop"),
         "push": ("bc-push", "density-push", "complete")}
ROWS = {"BC": {}, "BC+R": {"recovery": True}, "BC+R persist 3": {"recovery": True, "gate_persist": 3},
        "BC+R tangent": {"recovery": True, "blend": "tangent"}, "demonstrator": {"expert": True}}
COLORS = {"BC": "tab:red", "BC+R": "tab:blue", "BC+R persist 3": "tab:cyan", "BC+R tangent": "tab:purple",
          "demonstrator": "tab:gray"}


def cell_config(runs: Path, task: str, row: str, noise: float, seed: int, a: argparse.Namespace, out: Path) -> EvalConfig:
    policy, density, _ = TASKS[task]
    policy = a.policy or policy
    kw = dict(ROWS[row])
    if kw.pop("recovery", False):
        kw |= {"encoder": runs / "encoder", "density": runs / (a.density or density)}
    if not kw.get("expert"):
        kw["policy"] = runs / policy
    return EvalConfig(task=task, condition=a.condition, episodes=a.episodes, seed=seed, workers=a.workers,
                      action_noise=noise, out=out, **kw)


def done(cfg: EvalConfig) -> dict | None:
    """The summary of an earlier run of exactly this cell (same config), or None: an interrupted sweep resumes.

    A cell written before its BC run's config.json (recalibrated since, say by `b2m calibrate policy`) is rerun."""
    try:
        s = json.loads(Path(cfg.out).read_text())
        if cfg.policy is not None and Path(cfg.out).stat().st_mtime < (Path(cfg.policy) / "config.json").stat().st_mtime:
            return None
    except (OSError, ValueError):
        return None
    return s if s.get("config") == json.loads(json.dumps(to_json_dict(cfg), default=str)) else None


def sweep(a: argparse.Namespace, pool: EvalPool) -> list[dict]:
    """Every cell, pooled over the seeds; each keeps its per-seed eval JSONs for the paired comparison."""
    runs, evals = a.results / "runs", a.results / "action-noise"
    pooled = []
    for task in a.tasks:
        metric = TASKS[task][2]
        for noise in a.noise:
            for row in a.rows:
                k = n = 0
                per_seed, lengths, gates, files = [], [], [], []
                for seed in a.seeds:
                    tag = f"{task}-{a.condition}-{row.replace('+', 'p').replace(' ', '-')}-n{noise:g}-s{seed}"
                    if a.policy and row != "demonstrator":
                        tag = f"{a.policy}-{tag}"
                    if a.density and row.startswith("BC+R"):
                        tag = f"{a.density}-{tag}"
                    cfg = cell_config(runs, task, row, noise, seed, a, evals / f"{tag}.json")
                    s = done(cfg) if not a.force else None
                    if s is None:
                        s, _ = evaluate(cfg, pool=pool)
                    r = s["rates"][metric]
                    k, n = k + r["successes"], n + r["n"]
                    per_seed.append(r["successes"])
                    lengths.append(s["mean_length"])
                    files.append(str(cfg.out))
                    if "rho_bar" in s:
                        gates.append(s["rho_bar"]["mean"])
                lo, hi = wilson(k, n)
                pooled.append({"task": task, "noise_m": noise, "row": row, "metric": metric, "successes": k,
                               "episodes": n, "rate": k / n, "ci95": [lo, hi], "per_seed": per_seed,
                               "mean_length": float(np.mean(lengths)),
                               "rho_bar_mean": float(np.mean(gates)) if gates else None, "evals": files})
                print(f"{task} noise {noise:g} {row}: {metric} {k}/{n} = {100 * k / n:.1f}% [{100 * lo:.0f}, "
                      f"{100 * hi:.0f}] (per seed {per_seed})", flush=True)
    return pooled


def paired(cell: dict, bc: dict) -> dict:
    """``cell`` against BC on the same episodes (same env seeds and noise draws): the episodes only one of them
    solved, and the exact two-sided McNemar p-value of that split."""
    key = "drop_success" if cell["metric"] == "drop" else "success"
    gains = losses = 0
    for f, g in zip(cell["evals"], bc["evals"]):
        mine, theirs = ([json.loads(line) for line in Path(x).with_suffix(".jsonl").read_text().splitlines()]
                        for x in (f, g))
        assert [r["seed"] for r in mine] == [r["seed"] for r in theirs], f"{f} and {g} ran other episodes"
        gains += sum(m[key] and not t[key] for m, t in zip(mine, theirs))
        losses += sum(t[key] and not m[key] for m, t in zip(mine, theirs))
    return {"only_this_row": gains, "only_bc": losses, "mcnemar_p": mcnemar_p(gains, losses)}


def table(a: argparse.Namespace, pooled: list[dict]) -> list[str]:
    lines = []
    for task in a.tasks:
        metric = TASKS[task][2]
        at = {(c["noise_m"], c["row"]): c for c in pooled if c["task"] == task}
        lines += [f"**{task}**, {metric} %, {a.condition}, pooled over seeds {a.seeds} "
                  f"({a.episodes * len(a.seeds)} episodes a cell, 95% Wilson interval)", "",
                  "| noise std per axis | " + " | ".join(a.rows) + " |", "|---" * (len(a.rows) + 1) + "|"]
        for noise in a.noise:
            lines.append(f"| {100 * noise:g} cm | " + " | ".join(
                f"{100 * c['rate']:.1f} [{100 * c['ci95'][0]:.0f}, {100 * c['ci95'][1]:.0f}]"
                for c in (at[noise, r] for r in a.rows)) + " |")
        gated = [r for r in a.rows if r.startswith("BC+R")]
        if gated:
            lines += ["", "Mean `rho_bar` over the steps the policy chose (1: BC in full control), mean of the seeds:", "",
                      "| noise std per axis | " + " | ".join(gated) + " |", "|---" * (len(gated) + 1) + "|"]
            lines += [f"| {100 * noise:g} cm | " + " | ".join(f"{at[noise, r]['rho_bar_mean']:.3f}" for r in gated) + " |"
                      for noise in a.noise]
        if gated and "BC" in a.rows:
            lines += ["", "Paired with BC on the same episodes: episodes only this row solved / only BC solved "
                      "(exact McNemar p):", "",
                      "| noise std per axis | " + " | ".join(gated) + " |", "|---" * (len(gated) + 1) + "|"]
            for noise in a.noise:
                cells = [at[noise, r]["paired"] for r in gated]
                lines.append(f"| {100 * noise:g} cm | " + " | ".join(
                    f"{c['only_this_row']} / {c['only_bc']} (p {c['mcnemar_p']:.2g})" for c in cells) + " |")
        lines.append("")
    return lines


def plot(a: argparse.Namespace, pooled: list[dict], path: Path) -> None:
    fig, axes = plt.subplots(1, len(a.tasks), figsize=(5.2 * len(a.tasks), 3.8), squeeze=False)
    for ax, task in zip(axes[0], a.tasks):
        for j, row in enumerate(a.rows):
            cs = [c for c in pooled if c["task"] == task and c["row"] == row]
            x = np.array([c["noise_m"] for c in cs]) * 100 + (j - len(a.rows) / 2) * 0.03  # side by side
            y = np.array([c["rate"] for c in cs]) * 100
            err = [y - np.array([c["ci95"][0] for c in cs]) * 100, np.array([c["ci95"][1] for c in cs]) * 100 - y]
            ax.errorbar(x, y, yerr=err, marker="o", capsize=3, color=COLORS[row], label=row)
        ax.set_title(f"{task}, {a.condition}")
        ax.set_xlabel("actuation noise, std per axis and step (cm)")
        ax.set_ylabel(f"{TASKS[task][2]} % (95% Wilson CI)")
        ax.set_ylim(0, 100)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    tmp.replace(path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.005, 0.01, 0.02],
                   help="std of the noise on each axis of each step, metres")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    p.add_argument("--condition", default="nominal", choices=("nominal", "perturbed"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out-dir", type=Path, default=Path("benchmarks/results"))
    p.add_argument("--force", action="store_true", help="rerun cells whose eval JSON already holds the same config")
    p.add_argument("--policy", default=None,
                   help="another BC run under <results>/runs for the one task of --tasks (e.g. one trained on "
                        "--inject-noise data); its cells and outputs are named after it")
    p.add_argument("--density", default=None,
                   help="another density run under <results>/runs for the one task of --tasks (e.g. one trained on "
                        "the BC's own --inject-noise data); the BC+R cells and the outputs are named after it")
    a = p.parse_args()
    for flag in ("policy", "density"):
        if getattr(a, flag) and len(a.tasks) != 1:
            p.error(f"--{flag} names one task's run: pass a single --tasks")
    a.out_dir.mkdir(parents=True, exist_ok=True)
    name = ("action-noise" + ("" if a.condition == "nominal" else f"-{a.condition}") + (f"-{a.policy}" if a.policy else "")
            + (f"-{a.density}" if a.density else ""))
    with EvalPool(a.workers) as pool:  # one set of workers for every cell
        pooled = sweep(a, pool)
    if "BC" in a.rows:
        for c in pooled:
            if c["row"].startswith("BC+R"):
                c["paired"] = paired(c, next(b for b in pooled if b["task"] == c["task"] and
                                             b["noise_m"] == c["noise_m"] and b["row"] == "BC"))
    write_json(a.out_dir / f"{name}.json", {"results": str(a.results), "condition": a.condition, "seeds": a.seeds,
                                            "episodes_per_seed": a.episodes, "cells": pooled})
    lines = table(a, pooled)
    (a.out_dir / f"{name}.md").write_text("\n".join(lines))
    print("\n".join(lines))
    plot(a, pooled, a.out_dir / f"{name}.png")


if __name__ == "__main__":
    main()
