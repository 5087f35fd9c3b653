"""bf16 against fp32 training (`--precision`): speed, and what it does to each trained part.

    python benchmarks/bench_precision.py --results results             # speed, then retrain in bf16 and compare
    python benchmarks/bench_precision.py --results results --speed-only

Speed: training steps/s of the encoder (batch 133: 64 pairs plus the anchors), the small-CNN
and ResNet18 BC (batch 64) and the density (16 first images, decoder on), fp32 and bf16
calls interleaved, median of ``--repeats``. It times the networks only; the real runs add
batch assembly, which bf16 does not speed up.

Quality: retrains the reproduction's encoder, pick-and-drop BC and density with
``--precision bf16`` (same data, seeds and steps; the density on the fp32 encoder, so that
its NLL compares) into ``<results>/precision/``. Then it compares them with the fp32 runs
in ``<results>/runs``: the encoder's diagnostics, BC's valid loss and its drop % (BC alone
nominal, and BC+R perturbed with the fp32 encoder and density, ``--seed 1``, disjoint from
the tables'), and the density's valid NLL. The fp32 runs' training times come from their
own metrics.json, i.e. from whenever they were trained.
Writes ``benchmarks/results/precision.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from b2m.cli import main as b2m
from b2m.models.density import DensityConfig, DensityNet, density_loss
from b2m.models.encoder import Encoder, EncoderConfig
from b2m.models.policy import BCPolicy, PolicyConfig
from b2m.models.checkpoint import write_json


def _cases():
    x133 = torch.rand(133, 3, 64, 64).contiguous(memory_format=torch.channels_last)
    x64, g64 = x133[:64], torch.zeros(64, 1)
    o0, z, g = x133[:16], torch.randn(64, 3), torch.zeros(64)

    def policy(backbone):
        m = BCPolicy(PolicyConfig(backbone=backbone)).to(memory_format=torch.channels_last)
        return m, lambda: m(x64, g64).pow(2).mean()

    enc = Encoder(EncoderConfig()).to(memory_format=torch.channels_last)
    den = DensityNet(DensityConfig()).to(memory_format=torch.channels_last)
    return {"encoder": (enc, lambda: enc(x133).pow(2).mean()),
            "bc_cnn": policy("cnn"), "bc_resnet18": policy("resnet18"),
            "density": (den, lambda: density_loss(den, o0, g, z, 1.0, repeat=4)[0])}


def speed(repeats: int, steps: int = 5) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, list[float]]] = {}
    for name, (model, loss_fn) in _cases().items():
        opt = torch.optim.Adam(model.parameters())
        for _ in range(repeats):
            for bf16 in (False, True):  # interleaved, so that the machine's drift hits both
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                    for i in range(steps + 1):
                        if i == 1:
                            t = time.perf_counter()
                        opt.zero_grad()
                        loss_fn().backward()
                        opt.step()
                out.setdefault(name, {}).setdefault("bf16" if bf16 else "fp32", []).append(
                    steps / (time.perf_counter() - t))
    r = {n: {k: float(np.median(v)) for k, v in d.items()} for n, d in out.items()}
    for n, d in r.items():
        d["speedup"] = d["bf16"] / d["fp32"]
        print(f"{n}: fp32 {d['fp32']:.1f} steps/s, bf16 {d['bf16']:.1f} steps/s, x{d['speedup']:.2f}", flush=True)
    return r


def _drop(path: Path) -> int:
    return int(json.loads(path.read_text())["rates"]["drop"]["successes"])


def _metrics(run: Path) -> dict:
    return json.loads((run / "metrics.json").read_text())


def quality(results: Path, seed: int) -> dict:
    runs, out, data = results / "runs", results / "precision", results / "data"
    cfg = lambda run: json.loads((run / "config.json").read_text())["train"]  # noqa: E731
    fp = {"encoder": runs / "encoder", "bc": runs / "bc-pick-and-drop", "density": runs / "density-pick-and-drop"}
    bf = {k: out / k for k in fp}
    for part, run in fp.items():  # the reference rows are labelled fp32: make sure they are
        if _metrics(run).get("precision", "fp32") != "fp32":
            raise SystemExit(f"{run} was trained in {_metrics(run)['precision']}, but this benchmark compares bf16 "
                             "against fp32 reference runs (BC's default became --precision auto, i.e. bf16 on AMX); "
                             f"retrain the {part} with --precision fp32, or point --results at a folder of fp32 runs")
    common = ["--precision", "bf16", "--overwrite"]
    e = cfg(fp["encoder"])
    assert b2m(["train", "encoder", "--data", e["data"], "--out", str(bf["encoder"]), "--steps", str(e["steps"]),
                "--seed", str(e["seed"]), "--diagnose-data", str(data / "pick-and-drop.hdf5"),
                str(data / "push.hdf5"), *common]) == 0
    p = cfg(fp["bc"])
    assert b2m(["train", "policy", "--data", p["data"], "--out", str(bf["bc"]), "--steps", str(p["steps"]),
                "--seed", str(p["seed"]), *common]) == 0
    d = cfg(fp["density"])
    assert b2m(["train", "density", "--data", d["data"], "--encoder", str(fp["encoder"]), "--out",
                str(bf["density"]), "--steps", str(d["steps"]), "--seed", str(d["seed"]), *common]) == 0
    rows: dict[str, dict] = {}
    for prec, r in (("fp32", fp), ("bf16", bf)):
        diag = json.loads((r["encoder"] / "diagnostics.json").read_text())["datasets"]
        ex = diag["explore (valid episodes)"]
        row = {"encoder_train_s": _metrics(r["encoder"])["train_time_s"],
               "encoder_median_cm": ex["latent_error_cm_median"], "encoder_p90_cm": ex["latent_error_cm_p90"],
               "encoder_residual_fraction": ex["residual_fraction"],
               "encoder_unseen_pick_median_cm": diag["demos:pick-and-drop"]["latent_error_cm_median"],
               "bc_train_s": _metrics(r["bc"])["train_time_s"], "bc_best_valid": _metrics(r["bc"])["best_valid"],
               "density_train_s": _metrics(r["density"])["train_time_s"],
               "density_valid_nll": _metrics(r["density"])["best_valid"]}
        for cond, extra in (("nominal", []), ("perturbed", ["--encoder", str(fp["encoder"]), "--density", str(fp["density"])])):
            f = out / f"eval-{prec}-{cond}-seed{seed}.json"
            assert b2m(["eval", "--task", "pick-and-drop", "--policy", str(r["bc"]), *extra, "--condition", cond,
                        "--seed", str(seed), "--out", str(f)]) == 0
            row[f"{'bc' if cond == 'nominal' else 'bcr'}_{cond}_drop"] = _drop(f)
        rows[prec] = row
        print(prec, {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    return rows


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=1, help="evaluation seed (the tables use 0)")
    p.add_argument("--speed-only", action="store_true")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/precision.json"))
    a = p.parse_args()
    torch.set_num_threads(2)
    result = {"speed_steps_per_s": speed(a.repeats)}
    if not a.speed_only:
        result["quality"] = quality(a.results, a.seed)
    write_json(a.out, result)
    print(a.out)


if __name__ == "__main__":
    main()
