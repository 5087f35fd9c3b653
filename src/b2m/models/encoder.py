"""The equivariant encoder E: image -> z in R^3, trained so that E(s') = E(s) + a.

A plain CNN: the equivariance is learned from the actions, nothing in the layers enforces it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from b2m.models.common import as_image_batch, conv_trunk, fp32_head, trunk_out_size


@dataclass(frozen=True)
class EncoderConfig:
    image_size: int = 64
    """Input image side in pixels."""
    channels: int = 64
    """Channels of the first four conv layers (the paper: 64)."""
    last_channels: int = 8
    """Channels of the fifth conv layer (the paper: 8)."""
    hidden: int = 64
    """Units of the hidden FC layer (the paper: 64)."""
    latent_dim: int = 3
    """Dimension of z; equals the translational action dimension."""


class Encoder(nn.Module):
    def __init__(self, cfg: EncoderConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.trunk = conv_trunk(cfg.image_size, cfg.channels, cfg.last_channels)
        flat = cfg.last_channels * trunk_out_size(cfg.image_size) ** 2
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(flat, cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, cfg.latent_dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, 3, H, W) float in [0, 1] -> z: (B, 3), in the action's units (metres)."""
        h = self.trunk(x - 0.5)  # (B, 8, s, s)
        with fp32_head():
            return self.head(h.to(self.head[1].weight.dtype))  # back from bf16

    @torch.no_grad()
    def encode(self, images) -> torch.Tensor:
        """Validated images (B, H, W, 3) uint8 -> z (B, 3)."""
        return self(as_image_batch(images, self.cfg.image_size))


def equivariance_loss(z_t: torch.Tensor, z_tT: torch.Tensor, action_sum: torch.Tensor) -> torch.Tensor:
    """mean ||E(o_{t+T}) - E(o_t) - sum_k a_k||^2 over the batch."""
    return (z_tT - z_t - action_sum).pow(2).sum(-1).mean()


def anchor_loss(z_0: torch.Tensor) -> torch.Tensor:
    """mean ||E(o_0)||^2: the start pose sits at the latent origin."""
    return z_0.pow(2).sum(-1).mean()
