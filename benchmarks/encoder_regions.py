"""The encoder's latent error on pick-and-drop demonstrations, by where the gripper is and what it holds.

    python benchmarks/encoder_regions.py --results results --encoders encoder encoder-carry --explore explore explore-carry

``|E(o_t) - (tip_t - tip_0)|`` (cm) on every frame of the dataset's valid demonstrations (held out
from BC and the density) and of its first ``--train`` training ones, split into: gripper open;
closed away from the bin; closed over the bin (within 4 cm horizontally of where the episode
releases the cylinder). The exploration data D' shows the last region only with
``b2m collect explore --carry-prob``: in the default D' the object is never lifted. Also gives
the share of each region's frames misread by more than 5 cm. Writes
``benchmarks/results/encoder-regions[-<tag>].json`` and ``.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from b2m.data import open_dataset
from b2m.models.checkpoint import load_model, write_json, write_text
from b2m.models.common import as_image_batch

OVER_BIN = 0.04  # m: closed frames this close (horizontally) to the episode's release point
FAR_CM = 5.0
LIFTED = 0.05  # m: the object's centre this high is off the table (it rests at about 2 cm)


@torch.no_grad()
def latent_errors(encoder, ep) -> np.ndarray:
    z = np.concatenate([encoder(as_image_batch(ep.image[i:i + 128], encoder.cfg.image_size)).numpy()
                        for i in range(0, len(ep.image), 128)])  # (T, 3)
    return np.linalg.norm(z - (ep.ee_pos - ep.ee_pos[0]), axis=1) * 100


def regions(ep) -> dict[str, np.ndarray]:
    closed = ep.gripper[:, 0] >= 0.5
    releases = np.flatnonzero(closed[:-1] & ~closed[1:])  # the last closed frame before each opening
    over = np.zeros_like(closed)
    if len(releases):
        over = closed & (np.linalg.norm(ep.ee_pos[:, :2] - ep.ee_pos[releases[-1], :2], axis=1) < OVER_BIN)
    return {"open": ~closed, "closed, away from the bin": closed & ~over, "closed, over the bin": over}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--encoders", nargs="+", default=["encoder"], help="encoder runs under <results>/runs")
    p.add_argument("--data", default="pick-and-drop", help="dataset under <results>/data (without .hdf5)")
    p.add_argument("--train", type=int, default=40, help="training demonstrations to add to the valid ones")
    p.add_argument("--explore", nargs="*", default=["explore"],
                   help="exploration datasets under <results>/data: the share of their frames with the object lifted")
    p.add_argument("--tag", default="")
    a = p.parse_args()
    torch.set_num_threads(2)
    ds = open_dataset(a.results / "data" / f"{a.data}.hdf5")
    eps = [ds.episode(n) for n in ds.valid + ds.train[: a.train]]
    masks = [regions(e) for e in eps]
    out, lines = {"data": a.data, "episodes": len(eps), "encoders": {}}, [
        f"Latent error of E on {len(eps)} {a.data} demonstrations ({len(ds.valid)} valid + {min(a.train, len(ds.train))} "
        f"training), cm: median / p90 (share over {FAR_CM:g} cm), frames per region in the header.", ""]
    names = list(masks[0])
    counts = {k: int(sum(m[k].sum() for m in masks)) for k in names}
    lines += ["| encoder | " + " | ".join(f"{k} ({counts[k]})" for k in names) + " |", "|---" * (len(names) + 1) + "|"]
    for name in a.encoders:
        enc, _ = load_model(a.results / "runs" / name, "encoder")
        err = [latent_errors(enc.eval(), e) for e in eps]
        row = {}
        for k in names:
            v = np.concatenate([x[m[k]] for x, m in zip(err, masks)])
            row[k] = {"frames": int(len(v)), "median_cm": float(np.median(v)), "p90_cm": float(np.percentile(v, 90)),
                      "over_5cm": float((v > FAR_CM).mean())}
        out["encoders"][name] = row
        lines.append(f"| {name} | " + " | ".join(
            f"{row[k]['median_cm']:.2f} / {row[k]['p90_cm']:.2f} ({100 * row[k]['over_5cm']:.0f}%)" for k in names) + " |")
    out["explore_object_lifted"] = {}
    for name in dict.fromkeys(a.explore):  # the share of D' that shows the object off the table (in the gripper)
        d = open_dataset(a.results / "data" / f"{name}.hdf5")
        z = np.concatenate([d.episode(n).object_pos[:, 2] for n in d.episodes])
        out["explore_object_lifted"][name] = {"frames": int(len(z)), "lifted_share": float((z > LIFTED).mean())}
        lines.append(f"\n{name}: the object is more than {100 * LIFTED:g} cm up in {int((z > LIFTED).sum())} of {len(z)} frames.")
    print("\n".join(lines))
    stem = Path("benchmarks/results") / ("encoder-regions" + (f"-{a.tag}" if a.tag else ""))
    write_json(stem.with_suffix(".json"), out)
    write_text(stem.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {stem}.json and .md")


if __name__ == "__main__":
    main()
