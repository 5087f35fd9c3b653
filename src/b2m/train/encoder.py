"""``b2m train encoder``: fit E on exploration data so that actions become translations of z."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from b2m.config import TrainEncoderConfig, to_json_dict
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import load_model
from b2m.models.encoder import Encoder, EncoderConfig, anchor_loss, equivariance_loss
from b2m.train.common import Loop, fit, random_shift, shift_offsets, start_run


class TransitionPairs:
    """All (t, t + T) pairs with T in 1..max_T inside each episode, with their action sums."""

    def __init__(self, eps: FlatEpisodes, max_T: int) -> None:
        self.eps = eps
        a = eps.actions[:, :3].double().numpy()
        i, j = [], []
        for s, n in zip(eps.starts, eps.lengths):
            for T in range(1, max_T + 1):
                t = np.arange(s, s + n - T)
                i.append(t)
                j.append(t + T)
        self.i, self.j = np.concatenate(i), np.concatenate(j)
        # cumulative action sums restart at every episode: sum a[i..j-1] = cs[j] - cs[i]
        cs = np.zeros((len(a) + 1, 3))
        cs[1:] = np.cumsum(a, 0)
        self.action_sum = torch.from_numpy(cs[self.j] - cs[self.i]).float()

    def __len__(self) -> int:
        return len(self.i)


def _residuals(encoder: Encoder, pairs: TransitionPairs, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """Per-pair ||E(o_j) - E(o_i) - sum a|| and ||sum a||."""
    z = encode_all(encoder, pairs.eps)
    r = (z[pairs.j] - z[pairs.i] - pairs.action_sum).norm(dim=1).numpy()
    return r, pairs.action_sum.norm(dim=1).numpy()


@torch.no_grad()
def encode_all(encoder: Encoder, eps: FlatEpisodes, chunk: int = 512) -> torch.Tensor:
    out = [encoder(eps.to_float(slice(k, k + chunk))) for k in range(0, len(eps.images), chunk)]
    return torch.cat(out)


def run(cfg: TrainEncoderConfig) -> dict[str, Any]:
    split = start_run(cfg)
    train, valid, size = split.train, split.valid, split.image_size
    tp, vp = TransitionPairs(train, cfg.max_horizon), TransitionPairs(valid, cfg.max_horizon)
    model = Encoder(EncoderConfig(image_size=size, channels=cfg.channels)).to(memory_format=torch.channels_last)
    anchors = torch.as_tensor(train.starts)

    def batch(rng: np.random.Generator):
        k = rng.integers(0, len(tp), cfg.batch_size)
        idx = np.concatenate([tp.i[k], tp.j[k]])
        x, x0 = train.to_float(idx), train.to_float(anchors)
        if cfg.augment_shift:
            # both frames of a pair move alike, so that the shift cancels in E(o_j) - E(o_i); the anchors move
            # independently, which asks the start pose to sit at the origin whatever the shift
            dx, dy = shift_offsets(cfg.augment_shift, cfg.batch_size, rng)
            x = random_shift(x, cfg.augment_shift, rng, (np.tile(dx, 2), np.tile(dy, 2)))  # (2B, 3, H, W)
            x0 = random_shift(x0, cfg.augment_shift, rng)
        return x, tp.action_sum[k], x0

    def loss(b):
        x, asum, x0 = b
        z = model(torch.cat([x, x0]))  # one pass over pairs and anchors
        B = len(asum)
        l_eq = equivariance_loss(z[:B], z[B:2 * B], asum)
        l_anchor = anchor_loss(z[2 * B:])
        return l_eq + cfg.anchor_weight * l_anchor, {"equiv": l_eq.item(), "anchor": l_anchor.item()}

    def evaluate():
        r, n = _residuals(model, vp)
        z0 = model(valid.to_float(torch.as_tensor(valid.starts)))
        equiv, anchor = float((r**2).mean()), float(anchor_loss(z0))
        # The valid anchor term rests on one image per valid episode (one in the default D'), so it can outweigh
        # thousands of residuals in 'loss'; 'equivariance' leaves it out of the choice (both are logged).
        metric = equiv if cfg.select_on == "equivariance" else equiv + cfg.anchor_weight * anchor
        return metric, {"equiv": equiv, "anchor": anchor, "residual_mean_cm": float(r.mean() * 100),
                        "residual_fraction": float(r.mean() / n.mean())}

    train_cfg = {**to_json_dict(cfg), "image_size": size}
    loop = Loop("encoder", model, train_cfg, batch, loss, evaluate)
    metrics = fit(loop, cfg.out, cfg.steps, cfg.lr, cfg.eval_every, cfg.resume, desc="train encoder",
                  precision=cfg.precision, warmup_steps=cfg.warmup_steps)
    from b2m.train.diagnostics import diagnose_encoder

    diag = diagnose_encoder(cfg.out, [cfg.data, *cfg.diagnose_data], cfg.out)
    print(f"encoder: best valid at step {metrics['best_step']}; " + diagnostics_line(diag))
    return diag


def diagnostics_line(diag: dict[str, Any]) -> str:
    parts = []
    for name, d in diag["datasets"].items():
        parts.append(f"{name}: latent error median {d['latent_error_cm_median']:.2f} cm, "
                     f"p90 {d['latent_error_cm_p90']:.2f} cm (first images {d['start_error_cm_median']:.2f} cm off the "
                     f"origin), residual {100 * d['residual_fraction']:.1f}% of ||sum a||"
                     + (f", {d['dead_channels'][-2]} of the last conv layer's {d['channels'][-2]} channels dead"
                        if "dead_channels" in d else ""))
    return "; ".join(parts)


def load_encoder(run_dir: Path) -> Encoder:
    model, _ = load_model(run_dir, "encoder")
    return model  # type: ignore[return-value]
