"""Issue 4 ablations of the recovery: eta, eps, tau, log-density against density, per condition.

    python benchmarks/ablate_recovery.py --results results --episodes 100 --condition perturbed
    python benchmarks/ablate_recovery.py --results results --variants default paper-both --condition nominal
    python benchmarks/ablate_recovery.py --results results --condition perturbed --seeds 3 4

Each variant is one `b2m eval` of BC+recovery on pick-and-drop with the trained runs of a
`b2m reproduce` folder and the same protocol as the reproduced tables; only the
recovery/gate settings change. With ``--seeds`` other than the tables' 0, the rows pool the
episodes of every seed (choose defaults on seeds disjoint from the tables' 0-2). Writes
``benchmarks/results/ablation-<policy>-<condition>[-s<seeds>].{json,md}``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from b2m.config import EvalConfig
from b2m.evaluate.rollout import EvalPool, evaluate, wilson
from b2m.models.checkpoint import read_run_config, write_json, write_text


def variants(cal: dict, grip: dict, runs: Path) -> dict[str, dict]:
    """The grid, around the calibrated defaults (eps = the density run's calibrated quantile of held-out log rho, 2% by
    default, 5% before 2026-12-14; tau 0.5; eta = median step;
    the policy's close and release thresholds, ``grip``).

    A density run ``density-pick-and-drop-short`` beside the reproduced one (e.g. trained with
    ``b2m train density --steps 2500 --lr 5e-4``) adds a row for it.
    """
    eps, eta = cal["eps_log"], cal["eta"]
    one = grip.get("gripper_threshold", 0.5)
    grid: dict[str, dict] = {
        "BC alone": {"encoder": None, "density": None},
        "BC alone, close at p >= 0.5": {"encoder": None, "density": None, "gripper_threshold": 0.5},
        "BC alone, one threshold (release = close)": {"encoder": None, "density": None, "release_threshold": one},
        "default": {},
        "default, close at p >= 0.5": {"gripper_threshold": 0.5},
        "default, one threshold (release = close)": {"release_threshold": one},
        "paper-recovery (eta grad rho)": {"recovery_mode": "density"},
        "paper-gate (sigmoid((rho+eps)/tau))": {"gate_mode": "density"},
        "paper-both": {"recovery_mode": "density", "gate_mode": "density"},
        "eps - 2": {"eps": eps - 2.0},
        "eps - 1": {"eps": eps - 1.0},
        "eps + 1": {"eps": eps + 1.0},
        "eps + 2": {"eps": eps + 2.0},
        "eps = median": {"eps": cal["log_rho_valid_median"]},
        "tau 0.25": {"tau": 0.25},
        "tau 1.0": {"tau": 1.0},
        "tau 2.0": {"tau": 2.0},
        "eta x0.5": {"eta": 0.5 * eta},
        "eta x2": {"eta": 2.0 * eta},
        "persist 3 (b2m's gate window)": {"gate_persist": 3},
        "tangent blend (b2m's)": {"blend": "tangent"},
    }
    if (runs / "density-pick-and-drop-short" / "model.safetensors").exists():
        grid["density trained 2500 steps at lr 5e-4"] = {"density": runs / "density-pick-and-drop-short"}
    return grid


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--policy", default="bc-pick-and-drop", help="BC run under <results>/runs")
    p.add_argument("--condition", default="perturbed", choices=("nominal", "perturbed"))
    p.add_argument("--episodes", type=int, default=100, help="per evaluation seed")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="evaluation seeds, pooled (default: the tables' 0)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--max-episode-steps", type=int, default=None,
                   help="time limit override (default: the task's 100 steps, as in the reproduced tables)")
    p.add_argument("--variants", nargs="*", default=None, help="names from the grid (default: all)")
    p.add_argument("--out-dir", type=Path, default=Path("benchmarks/results"))
    p.add_argument("--blend", default="linear", choices=("linear", "tangent"),
                   help="BC+R's blend (default: the paper's linear one, which the README's numbers here use)")
    a = p.parse_args()
    runs = a.results / "runs"
    cal = read_run_config(runs / "density-pick-and-drop")["calibration"]
    grid = variants(cal, read_run_config(runs / a.policy).get("calibration", {}), runs)
    names = a.variants or list(grid)
    unknown = [n for n in names if n not in grid]
    if unknown:
        raise SystemExit(f"unknown variants {unknown}; choose from {list(grid)}")
    stem = (f"ablation-{a.policy}-{a.condition}" + (f"-T{a.max_episode_steps}" if a.max_episode_steps else "")
            + ("" if a.seeds == [0] else "-s" + "-".join(map(str, a.seeds))))
    rows = {}
    with EvalPool(a.workers) as pool:  # one set of workers for every row
        for name in names:
            kw = {"encoder": runs / "encoder", "density": runs / "density-pick-and-drop", "blend": a.blend, **grid[name]}
            counts = {"grasp": 0, "drop": 0}
            n = length = 0
            rho_bar = []
            for seed in a.seeds:
                tag = f"{len(rows):02d}" + ("" if a.seeds == [0] else f"-s{seed}")
                cfg = EvalConfig(task="pick-and-drop", policy=runs / a.policy, condition=a.condition, episodes=a.episodes,
                                 seed=seed, workers=a.workers, max_episode_steps=a.max_episode_steps,
                                 out=a.out_dir / stem / f"{tag}.json", **kw)
                s, _ = evaluate(cfg, pool=pool)
                for m in counts:
                    counts[m] += s["rates"][m]["successes"]
                n += s["episodes"]
                length += s["mean_length"] * s["episodes"]
                if "rho_bar" in s:
                    rho_bar.append(s["rho_bar"]["mean"])
            rate = {m: {"rate": k / n, "successes": k, "ci95": list(wilson(k, n))} for m, k in counts.items()}
            rows[name] = {"settings": {k: str(v) for k, v in grid[name].items()}, "grasp": rate["grasp"], "drop": rate["drop"],
                          "rho_bar_mean": sum(rho_bar) / len(rho_bar) if rho_bar else None, "mean_length": length / n}
            print(name, json.dumps(rows[name]), flush=True)
    write_json(a.out_dir / f"{stem}.json", {"condition": a.condition, "episodes": a.episodes, "seeds": a.seeds, "calibration": cal,
                                            "max_episode_steps": a.max_episode_steps,
                                            "variants": rows})
    limit = f", limit {a.max_episode_steps} steps" if a.max_episode_steps else ""
    seeds = "" if a.seeds == [0] else f", seeds {'-'.join(map(str, a.seeds))} pooled"
    lines = [f"| variant ({a.policy}, {a.condition}{limit}, {a.episodes * len(a.seeds)} episodes{seeds}) | grasp % [95% CI] | drop % [95% CI] "
             "| mean rho_bar |", "|---|---|---|---|"]
    for name, r in rows.items():
        cell = lambda m: f"{100 * m['rate']:.0f} [{100 * m['ci95'][0]:.0f}, {100 * m['ci95'][1]:.0f}]"  # noqa: E731
        rb = "-" if r["rho_bar_mean"] is None else f"{r['rho_bar_mean']:.2f}"
        lines.append(f"| {name} | {cell(r['grasp'])} | {cell(r['drop'])} | {rb} |")
    write_text(a.out_dir / f"{stem}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
