"""A BC run's xyz head on its held-out demonstration frames, open loop: the error of the action it acts on, and,
for a mixture head (``b2m train policy --action-modes K``), its mixture's mean, how often the most probable mode
changes from one frame to the next, and how far the mode acted on sits from the mean.

    python benchmarks/bc_head_offline.py results-seed1/runs/bc-pick-and-drop-m5-s1 results-seed1/data/pick-and-drop.hdf5

Prints one JSON object (lengths in mm, squared errors in mm^2 per step, summed over x, y, z).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import load_model
from b2m.train.common import set_threads


@torch.no_grad()
def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="a `b2m train policy` run folder")
    p.add_argument("data", help="the demonstrations it trained on (their held-out episodes are scored)")
    a = p.parse_args()
    set_threads()
    model, _ = load_model(a.run, "policy")
    with open_dataset(a.data) as ds:
        v = FlatEpisodes.load(ds, ds.valid)
    chunks = [np.arange(s, min(s + 512, len(v.images))) for s in range(0, len(v.images), 512)]
    raw = torch.cat([model(v.to_float(i), v.gripper[i]) for i in chunks])
    act, demo = 1000 * model.to_action(raw)[:, :3].numpy(), 1000 * v.actions[:, :3].numpy()
    out = {"run": a.run, "held_out_frames": len(demo), "action_modes": model.cfg.action_modes,
           "acted_sq_error_mm2": float(((act - demo) ** 2).sum(1).mean()),
           "acted_step_median_mm": float(np.median(np.linalg.norm(act, axis=1))),
           "demo_step_median_mm": float(np.median(np.linalg.norm(demo, axis=1)))}
    if model.cfg.action_modes > 1:
        mix = model.xyz_mixture(raw)
        mean = 1000 * (mix.mean * model.act_std + model.act_mean).numpy()
        best = mix.mixture_distribution.probs.argmax(1).numpy()
        out.update(mean_sq_error_mm2=float(((mean - demo) ** 2).sum(1).mean()),
                   top_weight_median=float(mix.mixture_distribution.probs.max(1).values.median()),
                   mode_changes_per_step=float(np.mean([np.mean(best[s + 1:s + n] != best[s:s + n - 1])
                                                        for s, n in zip(v.starts, v.lengths)])),
                   acted_vs_mean_median_mm=float(np.median(np.linalg.norm(act - mean, axis=1))))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
