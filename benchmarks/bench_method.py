"""Issue 3 figures for trained runs: encoder accuracy, OOD AUROC, recovery alone, act() latency.

    python benchmarks/bench_method.py --task pick-and-drop --data data/pick-and-drop.hdf5 \\
        --encoder runs/encoder --policy runs/bc-pick-and-drop --density runs/density-pick-and-drop \\
        --explore data/explore.hdf5 --out benchmarks/results/method-pick-and-drop.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

import b2m
from b2m.data import open_dataset
from b2m.envs import make_env
from b2m.models.common import as_image_batch
from b2m.evaluate.latency import act_latency
from b2m.evaluate.offmanifold import ood_auroc, recovery_alone
from b2m.models.checkpoint import write_json
from b2m.recovery import RecoveryWrapper
from b2m.train.diagnostics import diagnose_encoder


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--task", default="pick-and-drop")
    p.add_argument("--data", type=Path, default=Path("data/pick-and-drop.hdf5"))
    p.add_argument("--explore", type=Path, default=Path("data/explore.hdf5"))
    p.add_argument("--encoder", type=Path, default=Path("runs/encoder"))
    p.add_argument("--policy", type=Path, default=Path("runs/bc-pick-and-drop"))
    p.add_argument("--density", type=Path, default=Path("runs/density-pick-and-drop"))
    p.add_argument("--probes", type=int, default=100)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--latency-only", action="store_true", help="only the act() latencies")
    a = p.parse_args()
    torch.set_num_threads(2)
    r: dict = {"task": a.task}
    # Written beside the benchmark's results, never into the run folder, whose diagnostics.json
    # (all datasets, from training) the reproduce report reads.
    # Named after --out, so that benchmarking another encoder never overwrites the default's.
    diag_dir = a.out.with_name(f"{a.out.stem}-encoder-diagnostics") if a.out else Path(f"benchmarks/results/encoder-diagnostics-{a.task}")
    aug = b2m.load_policy(a.policy, encoder=a.encoder, density=a.density)
    r["calibration"] = {"eps": aug.gate.eps, "tau": aug.gate.tau, "eta": aug.recovery.eta}
    if not a.latency_only:
        r["encoder"] = diagnose_encoder(a.encoder, [a.explore, a.data], diag_dir)["datasets"]
        accuracy(r, aug, a)
    bc = b2m.load_policy(a.policy)
    obs, _ = make_env(a.task).reset(seed=0)
    # What recovery adds to any policy: a base policy that costs nothing, wrapped.
    free = RecoveryWrapper(lambda obs: np.zeros(4, np.float32), aug.core)
    r["latency"] = act_latency({"bc": bc, "bc_recovery": aug, "recovery_on_a_free_policy": free}, obs)
    r["latency"]["ratio_median"] = r["latency"]["bc_recovery"]["median_ms"] / r["latency"]["bc"]["median_ms"]
    r["latency"]["pieces_median_ms"] = pieces(aug, obs)
    out = a.out or Path(f"benchmarks/results/method-{a.task}" + ("-latency" if a.latency_only else "") + ".json")
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, r)
    print(json.dumps(r, indent=2))


def pieces(aug, obs, n: int = 400) -> dict[str, float]:
    """Median ms of each part of one BC+R act(): where the cost over BC goes, and the MACs behind the two CNNs."""
    core = aug.core
    x = as_image_batch(obs["image"], aug.bc.cfg.image_size)
    g = torch.as_tensor(np.asarray(obs["gripper"], np.float32)).view(1, 1)

    @torch.no_grad()  # the forwards as act() runs them; the gradient below needs autograd
    def bc_forward():
        return aug.bc(x, g)

    @torch.no_grad()
    def encoder_forward():
        return core.encoder(x)

    z, mix = encoder_forward()[0], core.mixture(0)
    parts = {"bc_forward": bc_forward, "encoder_forward": encoder_forward,
             "grad_log_rho": lambda: core.recovery(core.density, mix, z), "act_total": lambda: aug.act(obs)}
    out = {}
    for name, f in parts.items():
        for _ in range(20):
            f()
        ms = []
        for _ in range(n):
            t = time.perf_counter()
            f()
            ms.append((time.perf_counter() - t) * 1000)
        out[name] = float(np.median(ms))
    out["rest"] = out["act_total"] - out["bc_forward"] - out["encoder_forward"] - out["grad_log_rho"]
    out["bc_mmacs"] = multiply_adds(aug.bc, bc_forward) / 1e6
    out["encoder_mmacs"] = multiply_adds(core.encoder, encoder_forward) / 1e6
    return out


def multiply_adds(model: torch.nn.Module, forward) -> float:
    """Multiply-adds of ``model``'s Conv2d and Linear layers in one call of ``forward``, from their output shapes."""
    total = 0.0

    def hook(m, _inp, out):
        nonlocal total
        if isinstance(m, torch.nn.Conv2d):
            total += out.numel() * m.in_channels // m.groups * m.kernel_size[0] * m.kernel_size[1]
        else:
            total += out.numel() * m.in_features

    hooks = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, (torch.nn.Conv2d, torch.nn.Linear))]
    forward()
    for h in hooks:
        h.remove()
    return total


def accuracy(r: dict, aug, a: argparse.Namespace) -> None:
    """OOD AUROC and recovery alone, on probes displaced off the held-out demonstrations."""
    with open_dataset(a.data) as ds:
        r["ood"] = ood_auroc(aug.core, ds, n=2 * a.probes)
        print("ood", r["ood"], flush=True)
        r["recovery_alone"] = recovery_alone(aug.core, ds, n=a.probes)
        print("recovery", r["recovery_alone"], flush=True)


if __name__ == "__main__":
    main()
