"""Dead channels in trained encoders, and at initialisation, beside what each encoder measures.

    python benchmarks/dead_channels.py --data results/data/explore.hdf5 --runs results/runs/encoder ... \
        --init-seeds 0 1 2 3 4 --out benchmarks/results/dead-channels.json

For each ReLU of E (the five conv layers', then the hidden FC's), how many channels never fire on the valid
episodes of ``--data`` (`b2m.train.diagnostics.dead_channels`). A dead channel passes no gradient, so it stays
dead, and the paper's trunk has no normalisation layers to revive it. ``--init-seeds`` also counts them in
untrained encoders built as `b2m train encoder --seed S` builds them. Each trained run's line adds its kept
step, its valid residual (% of ||sum a||) and its held-out latent error from its own ``diagnostics.json``. Each
row also gives each layer's output standard deviation (`b2m.train.diagnostics.activation_stats`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import write_json
from b2m.models.encoder import Encoder, EncoderConfig
from b2m.train.diagnostics import activation_stats
from b2m.train.encoder import load_encoder


def run_figures(run: Path) -> dict:
    metrics = json.loads((run / "metrics.json").read_text())
    diag = json.loads((run / "diagnostics.json").read_text())["datasets"]["explore (valid episodes)"]
    return {"best_step": metrics["best_step"], "residual_fraction": diag["residual_fraction"],
            "latent_error_cm_median": diag["latent_error_cm_median"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=Path("results/data/explore.hdf5"))
    ap.add_argument("--runs", type=Path, nargs="*", default=[])
    ap.add_argument("--init-seeds", type=int, nargs="*", default=[])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/dead-channels.json"))
    args = ap.parse_args()
    with open_dataset(args.data) as ds:
        eps = FlatEpisodes.load(ds, ds.valid)
    rows = []
    for seed in args.init_seeds:
        torch.manual_seed(seed)  # as the trainer seeds torch before it builds the model
        enc = Encoder(EncoderConfig()).eval()
        rows.append({"name": f"untrained, seed {seed}", **activation_stats(enc, eps)})
    for run in args.runs:
        enc = load_encoder(run)
        rows.append({"name": str(run), **activation_stats(enc, eps), **run_figures(run)})
    for r in rows:
        extra = (f"  kept step {r['best_step']}, residual {100 * r['residual_fraction']:.1f}%, "
                 f"latent error {r['latent_error_cm_median']:.2f} cm" if "best_step" in r else "")
        std = ", ".join(f"{v:.3f}" for v in r["std"])
        print(f"{r['name']}: dead {r['dead']} of {r['channels']}, output std [{std}]{extra}")
    write_json(args.out, {"data": str(args.data), "episodes": "valid", "layers": ["conv1", "conv2", "conv3", "conv4",
                                                                                  "conv5", "fc"], "rows": rows})


if __name__ == "__main__":
    main()
