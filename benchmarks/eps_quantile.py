"""The gate's eps against success: the quantile of held-out log rho that calibrates it, on every BC+R cell.

    python benchmarks/eps_quantile.py --results results --seeds 3 4 --quantiles 0.05 0.02 0.01 0.005
    python benchmarks/eps_quantile.py --results results-ensemble --density-suffix=-ensemble --blend tangent \
        --seeds 3 4 5 6 --quantiles 0.05 0.02     # the paper-ensemble preset's BC+R

`b2m train density` sets the gate's offset eps at the ``--calibration-quantile`` (default
0.02; 0.05 until 2026-12-14, chosen with this script; `b2m calibrate density` recomputes it for a trained run) of log rho over the held-out demonstrations' latents. For each quantile this recomputes
eps with the training code's own function (`b2m.train.density.calibrate`, on the run's
valid episodes and its encoder's latents), then evaluates BC+R with it (`--eps`) on the
reproduced tables' BC+R cells: pick-and-drop with the BC and with the shifted-action BC, each
at nominal and under the authors' perturbation, and push at nominal. BC alone is evaluated
once per cell, as the reference. The paper's linear blend unless ``--blend``; 100 episodes per
cell and evaluation seed. Choose on seeds disjoint from the tables' (0) and the pooled rows'
(0-2). A cell whose eval JSON is already there with the same settings is read, not rerun. Writes one eval JSON per cell under <results>/eps-quantile/ and a table in
``benchmarks/results/eps-quantile[-<blend>].{json,md}``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from b2m.config import EvalConfig, to_json_dict
from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.evaluate.rollout import EvalPool, evaluate, wilson
from b2m.models.checkpoint import load_model, read_run_config, write_json, write_text
from b2m.train.density import calibrate
from b2m.train.encoder import encode_all

# cell -> (task, BC run, density run, condition, the rate that counts)
CELLS = {
    "nominal": ("pick-and-drop", "bc-pick-and-drop", "density-pick-and-drop", "nominal", "drop"),
    "perturbed": ("pick-and-drop", "bc-pick-and-drop", "density-pick-and-drop", "perturbed", "drop"),
    "shifted nominal": ("pick-and-drop", "bc-pick-and-drop-shift1", "density-pick-and-drop", "nominal", "drop"),
    "shifted perturbed": ("pick-and-drop", "bc-pick-and-drop-shift1", "density-pick-and-drop", "perturbed", "drop"),
    "push": ("push", "bc-push", "density-push", "nominal", "complete"),
}


@torch.no_grad()
def eps_at(density: Path, quantiles: list[float]) -> dict[float, float]:
    """The eps that `b2m train density --calibration-quantile q` would have stored, for each q."""
    net, cfg = load_model(density, "density")
    encoder, _ = load_model(cfg["encoder_run"], "encoder")
    net.eval(), encoder.eval()
    with open_dataset(cfg["train"]["data"]) as ds:
        train, valid = FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid)
    z_valid = encode_all(encoder, valid)
    return {q: calibrate(net, valid, z_valid, train, q)["eps_log"] for q in quantiles}


def done(cfg: EvalConfig) -> dict | None:
    """The summary of an earlier run of exactly this cell, so that adding seeds or quantiles reruns nothing else."""
    try:
        summary = json.loads(Path(cfg.out).read_text())
    except (OSError, ValueError):
        return None
    ignore = ("workers", "out")
    same = {k: v for k, v in summary.get("config", {}).items() if k not in ignore} == \
        {k: v for k, v in to_json_dict(cfg).items() if k not in ignore}
    return summary if same else None


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--quantiles", type=float, nargs="+", default=[0.05, 0.02, 0.01, 0.005])
    p.add_argument("--seeds", type=int, nargs="+", default=[3, 4], help="evaluation seeds")
    p.add_argument("--cells", nargs="+", default=list(CELLS), choices=list(CELLS))
    p.add_argument("--blend", default="linear", choices=("linear", "tangent"))
    p.add_argument("--gate-persist", type=int, default=1)
    p.add_argument("--density-suffix", default="", help="appended to the density runs' names: '-ensemble' for a "
                   "`--preset paper-ensemble` folder, whose BC+R uses density-<task>-ensemble")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None, help="default: benchmarks/results/eps-quantile[-<variant>]")
    a = p.parse_args()
    variant = (("" if a.blend == "linear" else f"-{a.blend}") + ("" if a.gate_persist == 1 else f"-persist{a.gate_persist}")
               + a.density_suffix)
    out = a.out or Path(f"benchmarks/results/eps-quantile{variant}")
    runs, out_dir = a.results / "runs", a.results / "eps-quantile"
    densities = sorted({CELLS[c][2] + a.density_suffix for c in a.cells})
    eps = {d: eps_at(runs / d, a.quantiles) for d in densities}
    for d in densities:
        stored = read_run_config(runs / d, "density")["calibration"]
        print(f"{d}: stored eps {stored['eps_log']:.3f} at q={stored['quantile']:g}; "
              + ", ".join(f"q={q:g}: {e:.3f}" for q, e in eps[d].items()), flush=True)

    rows = []

    def cell(name: str, q: float | None) -> None:
        task, policy, density, condition, metric = CELLS[name]
        density += a.density_suffix
        k = n = 0
        for s in a.seeds:
            kw = {} if q is None else {"encoder": runs / "encoder", "density": runs / density, "eps": eps[density][q],
                                       "blend": a.blend, "gate_persist": a.gate_persist}
            tag = f"{name.replace(' ', '-')}-" + ("bc" if q is None else f"q{q:g}{variant}") + f"-s{s}"
            cfg = EvalConfig(task=task, policy=runs / policy, condition=condition, episodes=a.episodes, seed=s,
                             workers=a.workers, out=out_dir / f"{tag}.json", **kw)
            summary = done(cfg) or evaluate(cfg, pool=pool)[0]
            k, n = k + summary["rates"][metric]["successes"], n + summary["episodes"]
        lo, hi = wilson(k, n)
        rows.append({"cell": name, "quantile": q, "eps": None if q is None else eps[density][q], "metric": metric,
                     "successes": k, "episodes": n, "rate": k / n, "ci95": [lo, hi]})
        label = "BC alone" if q is None else f"q={q:g} (eps {eps[density][q]:.2f})"
        print(f"{name}, {label}: {metric} {100 * k / n:.1f}% [{100 * lo:.0f}, {100 * hi:.0f}]", flush=True)

    with EvalPool(a.workers) as pool:
        for name in a.cells:
            cell(name, None)
            for q in a.quantiles:
                cell(name, q)
    write_json(out.with_suffix(".json"), {"seeds": a.seeds, "episodes_per_seed": a.episodes, "blend": a.blend,
                                          "gate_persist": a.gate_persist, "eps": eps, "rows": rows})
    lines = [f"| row | {' | '.join(a.cells)} | sum |", "|---|" + "---|" * (len(a.cells) + 1)]
    for q in [None, *a.quantiles]:
        rs = [r for r in rows if r["quantile"] == q]
        label = "BC alone" if q is None else f"BC+R, q = {q:g}"
        cells = [f"{100 * r['rate']:.1f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]" for r in rs]
        lines.append(f"| {label} | {' | '.join(cells)} | {sum(100 * r['rate'] for r in rs):.1f} |")
    eps_line = "; ".join(f"{d}: " + ", ".join(f"q={q:g} {e:.2f}" for q, e in eps[d].items()) for d in densities)
    text = (f"Drop % (push: complete %), pooled over evaluation seeds {a.seeds}, {a.episodes} episodes each; "
            f"blend {a.blend}, gate window {a.gate_persist}. eps: {eps_line}\n\n" + "\n".join(lines) + "\n")
    write_text(out.with_suffix(".md"), text)
    print(text)


if __name__ == "__main__":
    main()
