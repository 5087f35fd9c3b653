"""How the recovery's benefit grows with the size of the push: drop % of BC and BC+R against the push magnitude.

    python benchmarks/perturbation_sweep.py --results results --magnitudes 0.05 0.10 0.15 0.20

Each point is one `b2m eval` of pick-and-drop under the authors' perturbation protocol
(35 push steps in a direction theta ~ U[0, pi/2), gripper open, 9 still steps, the task's
100-step limit) with only ``--perturbation.magnitude`` changed, on the trained runs of a
`b2m reproduce` folder and the tables' seeds (``--seed 0``). The 0.10 m point is the
tables' perturbed cell. Writes ``benchmarks/results/perturbation-sweep.{json,md,png}``.

    python benchmarks/perturbation_sweep.py --results results --carry --magnitudes 0.05 0.10 0.15 0.20

``--carry`` sweeps the push with the object in hand instead (b2m's condition, as in
``benchmarks/carry_push.sh``: begun 5 steps after the first grasp, gripper held closed) and
writes ``benchmarks/results/carry-perturbation-sweep.{json,md,png}``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from b2m.config import CARRY_PUSH, EvalConfig, PerturbationConfig
from b2m.evaluate.rollout import EvalPool, evaluate
from b2m.models.checkpoint import write_json


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--policy", default="bc-pick-and-drop", help="BC run under <results>/runs")
    p.add_argument("--magnitudes", type=float, nargs="+", default=[0.05, 0.10, 0.15, 0.20])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out-dir", type=Path, default=Path("benchmarks/results"))
    p.add_argument("--blend", default="linear", choices=("linear", "tangent"),
                   help="BC+R's blend (default: the paper's linear one, which the README's numbers here use)")
    p.add_argument("--carry", action="store_true",
                   help="push mid-carry: 5 steps after the first grasp, with the gripper held closed")
    a = p.parse_args()
    runs = a.results / "runs"
    name_of = "carry-perturbation-sweep" if a.carry else "perturbation-sweep"
    when = CARRY_PUSH if a.carry else {}
    methods = {"BC": {}, "BC+R": {"encoder": runs / "encoder", "density": runs / "density-pick-and-drop",
                                "blend": a.blend}}
    rows: list[dict] = []
    with EvalPool(a.workers) as pool:  # one set of workers for every row
        for m in a.magnitudes:
            for name, kw in methods.items():
                cfg = EvalConfig(task="pick-and-drop", policy=runs / a.policy, condition="perturbed", episodes=a.episodes,
                                 seed=a.seed, workers=a.workers, perturbation=PerturbationConfig(magnitude=m, **when),
                                 out=a.out_dir / name_of / f"{name.replace('+', 'p')}-{m:.3f}.json", **kw)
                s, _ = evaluate(cfg, pool=pool)
                rows.append({"magnitude_m": m, "method": name, "grasp": s["rates"]["grasp"], "drop": s["rates"]["drop"],
                             "mean_length": s["mean_length"]})
                print(m, name, json.dumps(s["rates"]["drop"]), flush=True)
    write_json(a.out_dir / f"{name_of}.json", {"policy": a.policy, "episodes": a.episodes, "seed": a.seed,
                                               "carry": a.carry, "rows": rows})
    cell = lambda r: f"{100 * r['rate']:.0f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"  # noqa: E731
    lines = [f"| push (m) | BC drop % | BC+R drop % | BC+R - BC ({a.episodes} episodes, seed {a.seed}) |", "|---|---|---|---|"]
    for m in a.magnitudes:
        bc, bcr = (next(r for r in rows if r["magnitude_m"] == m and r["method"] == k) for k in methods)
        lines.append(f"| {m:.2f} | {cell(bc['drop'])} | {cell(bcr['drop'])} | "
                     f"{100 * (bcr['drop']['rate'] - bc['drop']['rate']):+.0f} |")
    (a.out_dir / f"{name_of}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for name, color in (("BC", "tab:red"), ("BC+R", "tab:blue")):
        rs = [r for r in rows if r["method"] == name]
        x = np.array([r["magnitude_m"] for r in rs]) * 100
        y = np.array([r["drop"]["rate"] for r in rs]) * 100
        lo = y - np.array([r["drop"]["ci95"][0] for r in rs]) * 100
        hi = np.array([r["drop"]["ci95"][1] for r in rs]) * 100 - y
        ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3, color=color, label=name)
    ax.set_xlabel("push magnitude (cm, over 35 steps" + (", mid-carry)" if a.carry else ")"))
    ax.set_ylabel("drop % (95% Wilson CI)")
    ax.set_ylim(0, 100)
    ax.legend()
    fig.tight_layout()
    tmp = a.out_dir / f".{name_of}.tmp.png"
    fig.savefig(tmp, dpi=110)
    tmp.replace(a.out_dir / f"{name_of}.png")


if __name__ == "__main__":
    main()
