"""Issue 2 figures: env speed, demonstrator success, collection time and dataset size.

    python benchmarks/bench_world.py [--seeds 200] [--out benchmarks/results/world.json]
    python benchmarks/bench_world.py --speed-only   # env speed alone, median of 5 runs
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from b2m.data.collect import record_episode
from b2m.envs import TASKS, make_env
from b2m.experts import TeleopNoiseConfig, make_expert


def env_speed(task: str, steps: int = 1000, repeats: int = 5) -> dict[str, float]:
    """Steps/s of env.step (physics + 64x64 render) in one process: median and best of ``repeats`` runs.

    The machine's speed drifts by tens of percent from minute to minute (shared cores), so one
    run is a poor estimate; the median is the figure we report.
    """
    env = make_env(task)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(env.action_space.low, env.action_space.high, (steps, 4)).astype(np.float32)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for a in acts:
            _, _, term, trunc, _ = env.step(a)  # every step renders the 64x64 observation
            if term or trunc:
                env.reset()
        rates.append(steps / (time.perf_counter() - t))
    return {"median": round(float(np.median(rates)), 1), "best": round(float(np.max(rates)), 1),
            "runs": [round(r, 1) for r in rates]}


def expert_success(task: str, seeds: int, noise: bool) -> float:
    env = make_env(task)
    cfg = None if noise else TeleopNoiseConfig.off()
    wins = [record_episode(env, make_expert(task, cfg, seed=1_000_000 + s), 1_000_000 + s)[1]["success"] for s in range(seeds)]
    return float(np.mean(wins))


def timed_cli(args: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "b2m.cli", *args], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--speed-only", action="store_true", help="only the env speed")
    p.add_argument("--seeds", type=int, default=200)
    p.add_argument("--out", type=Path, default=None, help="default: benchmarks/results/world[-speed].json")
    a = p.parse_args()
    r: dict = {"env_steps_per_s": {task: env_speed(task) for task in TASKS}}
    if not a.speed_only:
        r.update(collection_figures(a.seeds))
    r["cpu_count"] = os.cpu_count()
    out = a.out or Path("benchmarks/results/world-speed.json" if a.speed_only else "benchmarks/results/world.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(r, indent=2))
    print(json.dumps(r, indent=2))


def collection_figures(seeds: int) -> dict:
    """Demonstrator success over ``seeds`` seeds, and the default sets' collection time and size."""
    r: dict = {"expert_success": {}}
    for task in TASKS:
        r["expert_success"][task] = {
            "noise_on": expert_success(task, seeds, True),
            "noise_off": expert_success(task, seeds, False),
            "seeds": seeds,
        }
        print(task, r["expert_success"][task], flush=True)
    with tempfile.TemporaryDirectory() as d:
        pd, ex = Path(d) / "pick-and-drop.hdf5", Path(d) / "explore.hdf5"
        r["collect_pick_and_drop_s"] = round(timed_cli(["collect", "demos", "--task", "pick-and-drop", "--out", str(pd)]), 1)
        r["collect_explore_s"] = round(timed_cli(["collect", "explore", "--out", str(ex)]), 1)
        r["pick_and_drop_mb"] = round(pd.stat().st_size / 1e6, 2)
        r["explore_mb"] = round(ex.stat().st_size / 1e6, 2)
    return r


if __name__ == "__main__":
    main()
