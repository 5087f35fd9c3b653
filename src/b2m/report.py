"""results.md and results.json of ``b2m reproduce``: the paper's tables beside ours."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from b2m.config import to_json_dict
from b2m.models.checkpoint import write_json, write_text
from b2m.train.density import one_episode_note

ROW_TITLES = {
    "nominal": "Pick-and-drop",
    "shifted-nominal": "Shifted actions pick-and-drop",
    "perturbed": "Perturbed pick-and-drop",
    "shifted-perturbed": "Shifted actions, perturbed (not in the paper)",
}
PAPER_ROW = {"nominal": "nominal", "shifted-nominal": "shifted", "perturbed": "perturbed"}


def _cell(v: dict[str, Any] | None) -> str:
    if v is None:
        return "-"
    lo, hi = v["ci95"]
    return f"{100 * v['rate']:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def _solved(s: dict[str, Any]) -> str:
    if "rates_on_solved_seeds" not in s:
        return "-"
    if s["solved_seeds"] == 0:
        return "no seed solved by nominal BC"
    return f"{_cell(s['rates_on_solved_seeds']['drop'])} of {s['solved_seeds']}"


def _paper(paper, task, row, method, metric) -> str:
    v = paper.get((task, PAPER_ROW.get(row, "")), {}).get(method, {}).get(metric)
    return "-" if v is None else f"{100 * v:.0f}%"


def write_report(out: Path, cfg, results: dict, paper: dict, diag: dict, density_nll: dict, calib: dict,
                 figs: dict[str, str], wall: float, stage_wall: dict[str, float], method_note: str = "",
                 o0_gain: dict[str, float] | None = None, density_diag: dict[str, dict] | None = None) -> None:
    methods = list(dict.fromkeys(m for (_, _, m) in results))  # as evaluated: BC, BC+R, BC+R <blend>..., expert
    lines = [f"# b2m reproduction (preset `{cfg.preset}`, seed {cfg.seed})", "",
             *([method_note, ""] if method_note else []),
             "Ours: simulated MuJoCo tabletop, success rate with its 95% Wilson interval over "
             f"{next(iter(results.values()))['episodes']} seeded episodes per cell. "
             "Paper: real ABB YuMi, 20 trials per cell. `expert` is the scripted demonstrator "
             "(an upper reference). Rates 'on solved seeds' count only the seeds that the nominal "
             "BC policy solved, as the paper placed the object where BC succeeds.", "",
             "## Table I: pick-and-drop", "",
             "| condition | model | grasp (ours) | drop (ours) | grasp (paper) | drop (paper) | drop on solved seeds (ours) |",
             "|---|---|---|---|---|---|---|"]
    for row in ROW_TITLES:
        for method in methods:
            s = results.get(("pick-and-drop", row, method))
            if s is None:
                continue
            lines.append(f"| {ROW_TITLES[row]} | {method} | {_cell(s['rates']['grasp'])} | {_cell(s['rates']['drop'])} | "
                         f"{_paper(paper, 'pick-and-drop', row, method, 'grasp')} | "
                         f"{_paper(paper, 'pick-and-drop', row, method, 'drop')} | "
                         f"{_solved(s)} |")
    lines += ["", "## Table II: push", "", "| model | complete (ours) | complete (paper) |", "|---|---|---|"]
    for method in methods:
        s = results.get(("push", "nominal", method))
        if s is not None:
            lines.append(f"| {method} | {_cell(s['rates']['complete'])} | {_paper(paper, 'push', 'nominal', method, 'complete')} |")
    lines += ["", "## Encoder and density diagnostics", "",
              "| data | latent error median (cm) | p90 (cm) | equivariance residual (% of mean ||sum a||) |",
              "|---|---|---|---|"]
    for name, d in diag["datasets"].items():
        lines.append(f"| {name} | {d['latent_error_cm_median']:.2f} | {d['latent_error_cm_p90']:.2f} | "
                     f"{100 * d['residual_fraction']:.1f} |")
    o0_gain, density_diag = o0_gain or {}, density_diag or {}
    # a density near 0 nats ignores o_0 (where the object stands) and models every episode's path at once
    lines += ["", "| task | valid NLL | eps (calibrated) | eta (m/step) | reads o_0 (nats over another episode's o_0) | "
              "OOD AUROC, 5-15 cm off | recovery alone within 2 cm | first-FC units that fire |",
              "|---|---|---|---|---|---|---|---|"]
    for t, nll in density_nll.items():
        gain = f"{o0_gain[t]:+.2f}" if t in o0_gain else "-"
        dd = density_diag.get(t, {})
        auroc = f"{dd['ood']['auroc']:.3f} ({dd['ood']['pairs']} pairs)" if dd.get("ood") else "-"
        alone = (f"{100 * dd['recovery_alone']['success_rate']:.0f}% ({dd['recovery_alone']['starts']} starts)"
                 if dd.get("recovery_alone") else "-")
        alive = ", ".join(f"{m['channels'][-1] - m['dead'][-1]}/{m['channels'][-1]}" for m in dd.get("trunk", [])) or "-"
        lines.append(f"| {t} | {nll:.3f} | {calib[t]['eps_log']:.3f} | {calib[t]['eta']:.4f} | {gain} | {auroc} | "
                     f"{alone} | {alive} |")
    for t in density_nll:
        note = one_episode_note(calib[t].get("tail"))  # no tail: a run calibrated before it was recorded
        if note:
            lines += ["", f"{t}: {note}."]
    if density_diag:
        lines += ["", "From `b2m diagnose density` (`diagnostics/density-<task>/diagnostics.json`): the AUROC of "
                  "log rho for held-out demonstration states against the same states displaced 5-15 cm, recovery "
                  "alone (pi_R, BC off, 30 steps) from displaced states, and how many units of the FC after the "
                  "density's o_0 trunk fire on some first image (all it knows of o_0 passes through them)."]
    lines += ["", "## Figures", ""] + [f"- {k}: `{v}`" for k, v in figs.items()]
    total = sum(stage_wall.values())
    lines += ["", f"Wall time of this invocation: {wall:.0f} s; all stages as they ran (cached ones included): "
              f"{total:.0f} s = {total / 60:.1f} min. See `run.log` for the stages, versions and seeds.", ""]
    write_text(out / "results.md", "\n".join(lines))
    write_json(out / "results.json", {
        "preset": cfg.preset, "config": to_json_dict(cfg), "wall_s": wall, "stage_wall_s": stage_wall,
        "cells": [{"task": t, "row": r, "method": m, "rates": s["rates"],
                   "rates_on_solved_seeds": s.get("rates_on_solved_seeds"), "mean_length": s["mean_length"],
                   "rho_bar": s.get("rho_bar"), "episodes": s["episodes"], "env_steps_per_s": s.get("env_steps_per_s")}
                  for (t, r, m), s in results.items()],
        "paper": [{"task": t, "row": r, "method": m, "rates": v} for (t, r), d in paper.items() for m, v in d.items()],
        "encoder": diag, "density_valid_nll": density_nll, "density_o0_gain_nats": o0_gain, "calibration": calib, "figures": figs,
        "density_diagnostics": density_diag,
    })
