"""BC's gripper thresholds against drop %: the quantiles of p(close) over held-out frames that calibrate them.

    python benchmarks/close_quantile.py --results results --seeds 3 4 \
        --policies bc-pick-and-drop bc-pick-and-drop-seed1 bc-pick-and-drop-shift1 --quantiles 0.25 0.1 0.05
    python benchmarks/close_quantile.py --sweep release --results results --seeds 3 4 \
        --policies bc-pick-and-drop bc-pick-and-drop-shift1 --quantiles 0.02 0.05 0.1 0.2

`b2m train policy` places BC's close threshold at the ``--gripper-quantile`` (default 0.1; 0.25 until 2026-12-14,
moved on this script's measurements; `b2m calibrate policy` recomputes it for a trained run) of
p(close) over the held-out demonstrations' close moments. For each BC run under
<results>/runs and each quantile, this computes that threshold with the same function
(`b2m.train.policy.calibrate_gripper`, on the run's own valid episodes and action shift),
then evaluates pick-and-drop with it (`--gripper-threshold`, and `--release-threshold` the
run's own calibrated one, which `--gripper-threshold` alone would replace): BC alone at nominal, and BC+R (the run's encoder and density, the paper's
linear blend) at nominal and under the authors' perturbation (``--cells`` picks; "BC perturbed" adds BC alone
under it), 100 episodes per cell and
evaluation seed. Pick the quantile on seeds disjoint from the tables' (0) and the pooled
rows' (0-2). Writes one eval JSON per cell under <results>/close-quantile/ and a table in
``benchmarks/results/close-quantile.{json,md}``.

``--sweep release`` does the same for the release threshold instead (``--release-quantile``,
default 0.02: the quantile of p(close) over held-out carrying frames, below which the closed
gripper opens), and ``--sweep open`` the floor under it (``--release-open-quantile``: the
quantile of p(close) at held-out release moments), each with the run's own other quantiles;
their cells go to <results>/{release,open}-quantile/ and their tables to
``benchmarks/results/{release,open}-quantile.{json,md}`` unless ``--out`` is given. ``--thresholds-only``
evaluates nothing and prints the thresholds each quantile gives each run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from b2m.config import GRIPPER_QUANTILES, EvalConfig
from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.evaluate.rollout import EvalPool, evaluate, wilson
from b2m.models.checkpoint import load_model, write_json, write_text
from b2m.train.policy import calibrate_gripper, shifted_pairs

CELLS = {"BC nominal": ("nominal", False), "BC+R nominal": ("nominal", True), "BC+R perturbed": ("perturbed", True),
         "BC perturbed": ("perturbed", False)}


SWEPT = dict(zip(("close", "release", "open"), GRIPPER_QUANTILES))  # --sweep name: the quantile it sweeps


def thresholds(run: Path, quantiles: list[float], sweep: str) -> dict[float, tuple[float, float]]:
    """The (close, release) thresholds that `b2m train policy` would have stored with the quantile ``sweep`` names
    at q, and the run's own other quantiles, for each q."""
    model, cfg = load_model(run, "policy")
    model.eval()
    with open_dataset(cfg["train"]["data"]) as ds:
        valid = FlatEpisodes.load(ds, ds.valid)
    img, act = shifted_pairs(valid, cfg["train"]["shift_actions"])
    own = {k: cfg["train"].get(k, 0.0) for k in SWEPT.values()}
    out = {}
    with torch.no_grad():
        for q in quantiles:
            qs = {**own, SWEPT[sweep]: q}
            c = calibrate_gripper(model, valid, img, act, qs["gripper_quantile"], qs["release_quantile"],
                                  qs["release_open_quantile"])
            out[q] = (c["gripper_threshold"], c["release_threshold"])
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--policies", nargs="+", default=["bc-pick-and-drop"], help="pick-and-drop BC runs under <results>/runs")
    p.add_argument("--quantiles", type=float, nargs="+", default=[0.25, 0.1, 0.05])
    p.add_argument("--seeds", type=int, nargs="+", default=[3, 4], help="evaluation seeds")
    p.add_argument("--cells", nargs="+", default=list(CELLS)[:3], choices=list(CELLS),
                   help="default: the first three (BC alone perturbed only when asked)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--sweep", default="close", choices=list(SWEPT),
                   help="which quantile to sweep: --gripper-quantile, --release-quantile or --release-open-quantile")
    p.add_argument("--out", type=Path, default=None, help="default: benchmarks/results/<sweep>-quantile")
    p.add_argument("--thresholds-only", action="store_true",
                   help="evaluate nothing: print each run's (close, release) thresholds at each quantile")
    a = p.parse_args()
    if a.thresholds_only:
        for name in a.policies:
            for q, (t, release) in thresholds(a.results / "runs" / name, a.quantiles, a.sweep).items():
                print(f"{a.results}/runs/{name} {a.sweep} q={q:g}: close {t:.3f}, release {release:.3f}")
        return
    a.out = a.out or Path(f"benchmarks/results/{a.sweep}-quantile")
    runs, out_dir = a.results / "runs", a.results / f"{a.sweep}-quantile"
    rec = {"encoder": runs / "encoder", "density": runs / "density-pick-and-drop"}
    rows = []
    with EvalPool(a.workers) as pool:
        for name in a.policies:
            for q, (t, release) in thresholds(runs / name, a.quantiles, a.sweep).items():
                for cell in a.cells:
                    condition, with_recovery = CELLS[cell]
                    k = n = 0
                    for s in a.seeds:
                        tag = f"{name}-q{q:g}-{cell.replace(' ', '-').replace('+', 'p')}-s{s}"
                        cfg = EvalConfig(task="pick-and-drop", policy=runs / name, condition=condition,
                                         episodes=a.episodes, seed=s, workers=a.workers, gripper_threshold=t,
                                         release_threshold=release,
                                         out=out_dir / f"{tag}.json", **(rec if with_recovery else {}))
                        summary, _ = evaluate(cfg, pool=pool)
                        k, n = k + summary["rates"]["drop"]["successes"], n + summary["episodes"]
                    lo, hi = wilson(k, n)
                    rows.append({"policy": name, "quantile": q, "threshold": t, "release_threshold": release, "cell": cell, "seeds": a.seeds,
                                 "successes": k, "episodes": n, "rate": k / n, "ci95": [lo, hi]})
                    print(f"{name} {a.sweep} q={q:g} (close {t:.3f}, release {release:.3f}) {cell}: "
                          f"{100 * k / n:.1f}% [{100 * lo:.0f}, {100 * hi:.0f}]", flush=True)
    write_json(Path(f"{a.out}.json"), {"sweep": a.sweep, "seeds": a.seeds, "episodes_per_seed": a.episodes, "rows": rows})
    lines = [f"| BC run | {a.sweep} quantile (close / release threshold) | {' | '.join(a.cells)} |", "|---|---|" + "---|" * len(a.cells)]
    for name in a.policies:
        for q in a.quantiles:
            rs = [r for r in rows if r["policy"] == name and r["quantile"] == q]
            cells = [f"{100 * r['rate']:.1f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]" for r in rs]
            lines.append(f"| {name} | {q:g} ({rs[0]['threshold']:.3f} / {rs[0]['release_threshold']:.3f}) | "
                         f"{' | '.join(cells)} |")
    text = f"Drop %, pooled over evaluation seeds {a.seeds}, {a.episodes} episodes each\n\n" + "\n".join(lines) + "\n"
    write_text(Path(f"{a.out}.md"), text)
    print(text)


if __name__ == "__main__":
    main()
