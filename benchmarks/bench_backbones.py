"""BC backbones side by side: training speed, and act() latency of BC and BC+recovery.

    python benchmarks/bench_backbones.py --encoder runs/encoder --density runs/density-pick-and-drop

Latency needs no training (it does not depend on the weights), so both backbones are built
fresh; the encoder and density come from trained runs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from b2m.envs import make_env
from b2m.evaluate.latency import act_latency
from b2m.models.checkpoint import load_model
from b2m.models.policy import BCPolicy, PolicyConfig
from b2m.recovery import AugmentedPolicy, BCAgent


def train_speed(backbone: str, steps: int = 10) -> float:
    m = BCPolicy(PolicyConfig(backbone=backbone)).to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(m.parameters())
    x = torch.rand(64, 3, 64, 64).contiguous(memory_format=torch.channels_last)
    g = torch.zeros(64, 1)
    for i in range(steps + 3):
        if i == 3:
            t = time.perf_counter()
        loss = m(x, g).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return steps / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--encoder", type=Path, default=Path("runs/encoder"))
    p.add_argument("--density", type=Path, default=Path("runs/density-pick-and-drop"))
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/backbones.json"))
    a = p.parse_args()
    torch.set_num_threads(2)
    enc, _ = load_model(a.encoder, "encoder")
    dens, dcfg = load_model(a.density, "density")
    obs, _ = make_env("pick-and-drop").reset(seed=0)
    r = {}
    for backbone in ("cnn", "resnet18"):
        bc = BCPolicy(PolicyConfig(backbone=backbone)).eval()
        aug = AugmentedPolicy(bc, enc, dens, calibration=dcfg["calibration"])
        lat = act_latency({"bc": BCAgent(bc), "bc_recovery": aug}, obs)
        lb, la = lat["bc"], lat["bc_recovery"]
        r[backbone] = {"train_steps_per_s_batch64": train_speed(backbone), "act_bc": lb, "act_bc_recovery": la,
                       "ratio_median": la["median_ms"] / lb["median_ms"], "ratio_p99": la["p99_ms"] / lb["p99_ms"]}
        print(backbone, r[backbone], flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(r, indent=2))


if __name__ == "__main__":
    main()
