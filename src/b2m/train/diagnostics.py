"""Encoder diagnostics: equivariance residual, latent vs ground truth, and the latent map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch
from torch import nn

from b2m.config import DiagnoseEncoderConfig
from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.envs import scene
from b2m.models.checkpoint import load_model, write_json
from b2m.train.encoder import TransitionPairs, _residuals, encode_all


def relu_widths(encoder) -> list[int]:
    """The channel count behind each ReLU of E: the five conv layers', then the hidden FC's."""
    return [m.out_channels for m in encoder.trunk if isinstance(m, nn.Conv2d)] + [encoder.cfg.hidden]


class ChannelWatch:
    """Per-channel peak and moments of some layers' outputs over every forward pass inside the ``with`` block.

    ``layers`` are modules whose outputs are post-ReLU (``nn.ReLU`` itself), or any module listed in
    ``rectify`` too, whose output is rectified here (a Linear followed by ``F.relu``). Channels are dim 1.
    """

    def __init__(self, layers: list[nn.Module], rectify: tuple[nn.Module, ...] = ()) -> None:
        self.layers, self.rectify = layers, rectify
        self.peak: dict[int, torch.Tensor] = {}
        self.moments = {k: torch.zeros(3, dtype=torch.float64) for k in range(len(layers))}  # count, sum, sum of squares

    def _hook(self, k: int, layer: nn.Module):
        def hook(_m, _i, out):  # out: (B, C, h, w) after a conv, (B, C) after an FC
            out = out.detach().double()
            if any(layer is r for r in self.rectify):
                out = out.clamp_min(0)
            p = out.amax(dim=[d for d in range(out.ndim) if d != 1]).float()
            self.peak[k] = p if k not in self.peak else torch.maximum(self.peak[k], p)
            self.moments[k] += torch.stack([torch.tensor(float(out.numel()), dtype=torch.float64), out.sum(),
                                            out.square().sum()])
        return hook

    def __enter__(self) -> "ChannelWatch":
        self.handles = [m.register_forward_hook(self._hook(k, m)) for k, m in enumerate(self.layers)]
        return self

    def __exit__(self, *exc) -> None:
        for h in self.handles:
            h.remove()

    def stats(self) -> dict[str, list]:
        """``dead``: channels that never fired, per layer; ``std``: of its output over every image, position, channel."""
        std = []
        for k in range(len(self.layers)):
            n, s1, s2 = self.moments[k].tolist()
            std.append(float(max(s2 / n - (s1 / n) ** 2, 0.0) ** 0.5))
        return {"dead": [int((self.peak[k] <= 0).sum()) for k in range(len(self.layers))], "std": std}


@torch.no_grad()
def _encode_with_stats(encoder, eps: FlatEpisodes, chunk: int = 512) -> tuple[torch.Tensor, dict[str, list]]:
    """E of every image of ``eps`` and, from the same forward pass, :func:`activation_stats`."""
    layers = [m for m in encoder.trunk if isinstance(m, nn.ReLU)] + [m for m in encoder.head if isinstance(m, nn.ReLU)]
    with ChannelWatch(layers) as watch:
        z = encode_all(encoder, eps, chunk)
    return z, {**watch.stats(), "channels": relu_widths(encoder)}


def activation_stats(encoder, eps: FlatEpisodes, chunk: int = 512) -> dict[str, list]:
    """For each ReLU of E (the five conv layers', then the hidden FC's), on ``eps``: ``dead``, how many channels
    never fire, ``std``, the standard deviation of its output over every image, position and channel, and
    ``channels``, how many it has.

    A channel that is zero on every image passes no gradient either, so it stays dead: the paper's trunk has no
    normalisation layers, and whole channels die early in training (docs/results.md, "Dead channels in the encoder").
    ``std`` shows how the signal shrinks with depth at torch's default initialisation.
    """
    return _encode_with_stats(encoder, eps, chunk)[1]


def dead_channels(encoder, eps: FlatEpisodes, chunk: int = 512) -> list[int]:
    """For each ReLU of E: how many channels never fire on ``eps`` (see :func:`activation_stats`)."""
    return activation_stats(encoder, eps, chunk)["dead"]


def measure(encoder, eps: FlatEpisodes) -> tuple[dict[str, float], np.ndarray]:
    z, stats = _encode_with_stats(encoder, eps)  # one pass gives the latents and the dead channels
    z = z.numpy()
    rel = eps.ee_pos - eps.ee_pos[eps.first_index]  # ee_pos(s) - ee_pos(o_0)
    err = np.linalg.norm(z - rel, axis=1) * 100
    # Where each episode's first image lands (the anchor's miss), and the error once that offset is removed:
    # the density is conditioned on o_0, so an offset that o_0 sets is one it can absorb.
    start = np.linalg.norm(z[eps.starts], axis=1) * 100
    err_from_start = np.linalg.norm(z - z[eps.first_index] - rel, axis=1) * 100
    r, n = _residuals(encoder, TransitionPairs(eps, 3))
    return {
        "episodes": len(eps.lengths),
        "steps": int(eps.lengths.sum()),
        "latent_error_cm_median": float(np.median(err)),
        "latent_error_cm_p90": float(np.percentile(err, 90)),
        "start_error_cm_median": float(np.median(start)),
        "latent_error_from_start_cm_median": float(np.median(err_from_start)),
        "residual_mean_cm": float(r.mean() * 100),
        "action_sum_mean_cm": float(n.mean() * 100),
        "residual_fraction": float(r.mean() / n.mean()),
        "dead_channels": stats["dead"],
        "channels": stats["channels"],
    }, z


def plot_latent_map(path: Path, panels: list[tuple[str, FlatEpisodes, np.ndarray]], max_traj: int = 20) -> Path:
    """Like the paper's latent-space figure: E of demonstration trajectories on the table plane."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.2), squeeze=False)
    tx, ty = scene.TABLE_HALF
    home = scene.HOME_POS
    for ax, (name, eps, z) in zip(axes[0], panels):
        ax.add_patch(plt.Rectangle((-tx - home[0], -ty - home[1]), 2 * tx, 2 * ty, fill=False, lw=1.5, color="saddlebrown",
                                   label="table (true)"))
        b = scene.BIN_POS[:2] - home[:2]
        ax.add_patch(plt.Circle(b, scene.BIN_INNER_RADIUS, fill=False, color="goldenrod", lw=1.5, label="bin (true)"))
        for e in range(min(max_traj, len(eps.lengths))):
            s, n = eps.starts[e], eps.lengths[e]
            rel = eps.ee_pos[s:s + n] - eps.ee_pos[s]
            ax.plot(rel[:, 0], rel[:, 1], color="0.75", lw=0.8, label="true path" if e == 0 else None)
            ax.plot(z[s:s + n, 0], z[s:s + n, 1], lw=1.0, label="E(o_t)" if e == 0 else None)
        ax.plot(0, 0, "k*", ms=10, label="start pose (origin)")
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("z_x (m)")
        ax.set_ylabel("z_y (m)")
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def diagnose_encoder(run: Path, data: list[Path], out: Path | None = None) -> dict[str, Any]:
    encoder, _ = load_model(run, "encoder")
    out = Path(out or run)
    out.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = {"run": str(run), "datasets": {}}
    panels = []
    for path in data:
        with open_dataset(path) as ds:
            if ds.image_shape[0] != encoder.cfg.image_size:
                raise ValueError(f"{path}: images are {ds.image_shape[0]} px but the encoder expects "
                                 f"{encoder.cfg.image_size} px; collect data with --image-size {encoder.cfg.image_size}")
            names = ds.valid if ds.kind == "explore" else ds.episodes  # demos were never seen by E
            eps = FlatEpisodes.load(ds, names)
            key = f"{ds.kind}:{ds.task}" if ds.kind == "demos" else "explore (valid episodes)"
        m, z = measure(encoder, eps)
        result["datasets"][key] = {"path": str(path), **m}
        if ds.kind == "demos":
            panels.append((f"{ds.task} demonstrations", eps, z))
    if panels:
        result["latent_map"] = str(plot_latent_map(out / "latent_map.png", panels))
    write_json(out / "diagnostics.json", result)
    return result


def run_diagnose(cfg: DiagnoseEncoderConfig) -> None:
    import json

    print(json.dumps(diagnose_encoder(cfg.run, list(cfg.data), cfg.out), indent=2))
