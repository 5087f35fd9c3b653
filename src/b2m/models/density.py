"""The conditional Mixture Density Network rho(z | o_0, g).

Its trunk sees only o_0, the episode's first image (which shows where the object is),
never the current image: conditioning on the current image would let the density read the
gripper's position off the image and collapse. g is the gripper state (0 open, 1 closed);
with ``phases = 3`` (b2m's variant) it also tells the open gripper before the first close
(0) from the open gripper after a release (2), whose demonstrated positions differ: the
frames after a pick-and-drop release sit over the bin, where an open gripper that was
never closed has no business. An auxiliary decoder reconstructs o_0 from the trunk's feature map, which steadies training.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import torch
from torch import nn
from torch import distributions as D
from torch.nn import functional as F

from b2m.models.common import conv_trunk, elu_variance, fp32_head, make_mixture, trunk_out_size


@dataclass(frozen=True)
class DensityConfig:
    image_size: int = 64
    """Side of o_0 in pixels."""
    n_components: int = 10
    """Mixture components N (the paper: 10)."""
    latent_dim: int = 3
    """Dimension of z."""
    channels: int = 64
    """Channels of the trunk's first four conv layers."""
    last_channels: int = 8
    """Channels of the trunk's last conv layer."""
    hidden: int = 16
    """Units of the two FC layers (the authors' code: 16)."""
    var_floor: float = 1e-3
    """Lower bound on each component variance, in normalised latent units."""
    decoder: bool = True
    """Build the auxiliary deconvolution decoder of o_0."""
    phases: int = 2
    """Gripper contexts: 2 = the gripper state (the paper's); 3 = open before the first close, closed, open after."""
    o0_mean_image: bool = False
    """Centre o_0 on the per-pixel mean of the training first images (b2m's) instead of on 0.5 (see TrainDensityConfig)."""

    def __post_init__(self) -> None:
        if self.phases not in (2, 3):
            raise ValueError(f"phases must be 2 (gripper state) or 3 (open before / closed / open after), got {self.phases}")


def gripper_context(closed, ever_closed, phases: int) -> np.ndarray:
    """The density's context of steps with gripper ``closed`` (bool or array) after ``ever_closed`` so far.

    phases 2: 1 closed, 0 open. phases 3: 1 closed, 0 open and never closed yet, 2 open after a close.
    """
    closed = np.asarray(closed, bool)
    if phases == 2:
        return closed.astype(np.int64)
    return np.where(closed, 1, np.where(np.asarray(ever_closed, bool), 2, 0)).astype(np.int64)


class DensityNet(nn.Module):
    def __init__(self, cfg: DensityConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.trunk = conv_trunk(cfg.image_size, cfg.channels, cfg.last_channels)
        s = trunk_out_size(cfg.image_size)
        self.fc1 = nn.Linear(cfg.last_channels * s * s, cfg.hidden)
        self.fc2 = nn.Linear(cfg.hidden + cfg.phases - 1, cfg.hidden)
        n, d = cfg.n_components, cfg.latent_dim
        self.mean_head = nn.Linear(cfg.hidden, n * d)
        self.var_head = nn.Linear(cfg.hidden, n * d)
        self.logit_head = nn.Linear(cfg.hidden, n)
        if cfg.decoder:
            # Three stride-2 ConvTranspose layers from the trunk's last map (9x9 at 64 px) to
            # ~8x its size, then resized to the image; wider ones cost 30x more time on a CPU.
            self.decoder = nn.Sequential(
                nn.ConvTranspose2d(cfg.last_channels, 32, 4, 2, 1), nn.ReLU(),
                nn.ConvTranspose2d(32, 32, 4, 2, 1), nn.ReLU(),
                nn.ConvTranspose2d(32, 3, 4, 2, 1),
            )
        # z is modelled as (z - z_mean) / z_scale: the latents span ~0.3 m, while the
        # ELU + 1 variance head starts near 1. Fitted on training latents, saved with the weights.
        self.register_buffer("z_mean", torch.zeros(cfg.latent_dim))
        self.register_buffer("z_scale", torch.ones(()))
        if cfg.o0_mean_image:
            # The first images of one task differ only where the object (and target) stand: minus
            # their mean, what is left is mostly the object, which is what the density must read.
            self.register_buffer("o0_mean", torch.full((1, 3, cfg.image_size, cfg.image_size), 0.5))

    def set_normalizer(self, z: torch.Tensor, o0: torch.Tensor | None = None) -> None:
        """z: (N, 3) training latents; o0: (M, 3, H, W) training first images (read with ``o0_mean_image``)."""
        self.z_mean.copy_(z.mean(0))
        self.z_scale.copy_(z.std(0).mean().clamp_min(1e-4))
        if self.cfg.o0_mean_image:
            if o0 is None:
                raise ValueError("o0_mean_image needs the training first images: set_normalizer(z, o0)")
            self.o0_mean.copy_(o0.mean(0, keepdim=True))

    def features(self, o0: torch.Tensor) -> torch.Tensor:
        return self.trunk(o0 - (self.o0_mean if self.cfg.o0_mean_image else 0.5))  # (B, C, s, s)

    def context_features(self, g: torch.Tensor) -> torch.Tensor:
        """(B,) gripper contexts -> (B, phases - 1): g itself for 2 phases, indicators of contexts 1 and 2 for 3."""
        if self.cfg.phases == 2:
            return g.float().unsqueeze(1)
        return F.one_hot(g.long(), self.cfg.phases)[:, 1:].float()

    def mixture_params(self, fmap: torch.Tensor, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        with fp32_head():
            return self._mixture_params(fmap.to(self.fc1.weight.dtype), g)  # back from bf16

    def _mixture_params(self, fmap: torch.Tensor, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        B = fmap.shape[0]
        n, d = self.cfg.n_components, self.cfg.latent_dim
        h = F.relu(self.fc1(torch.flatten(fmap, 1)))
        h = F.relu(self.fc2(torch.cat([h, self.context_features(g.view(B))], 1)))
        means = self.mean_head(h).view(B, n, d)
        var = elu_variance(self.var_head(h), self.cfg.var_floor).view(B, n, d)
        return means, var, self.logit_head(h)

    def forward(self, o0: torch.Tensor, g: torch.Tensor, repeat: int = 1) -> tuple[D.MixtureSameFamily, torch.Tensor | None]:
        """o0: (B, 3, H, W) in [0, 1]; g: (B * repeat,) gripper contexts. Returns (mixture over normalised z, recon of o0).

        With ``repeat`` > 1 each o_0 conditions ``repeat`` consecutive entries of g (and of
        the z later scored), so the trunk runs once per distinct first image.
        """
        fmap = self.features(o0)
        mix = make_mixture(*self.mixture_params(fmap.repeat_interleave(repeat, 0), g))
        recon = None
        if self.cfg.decoder:
            recon = torch.sigmoid(F.interpolate(self.decoder(fmap), size=o0.shape[-2:], mode="bilinear", align_corners=False))
        return mix, recon

    def log_prob(self, mix: D.MixtureSameFamily, z: torch.Tensor) -> torch.Tensor:
        """log rho(z) in the units of z: includes the Jacobian of the normalisation."""
        u = (z - self.z_mean) / self.z_scale
        return mix.log_prob(u) - self.cfg.latent_dim * torch.log(self.z_scale)


def density_loss(net: DensityNet, o0: torch.Tensor, g: torch.Tensor, z: torch.Tensor,
                 recon_weight: float, repeat: int = 1) -> tuple[torch.Tensor, dict[str, float]]:
    """-mean log rho(E(o_t) | o_0, g) (z from a frozen E) + recon_weight * mean (o_0 - o0_hat)^2."""
    mix, recon = net(o0, g, repeat)
    nll = -net.log_prob(mix, z).mean()
    rec = F.mse_loss(recon, o0) if recon is not None else torch.zeros(())
    return nll + recon_weight * rec, {"nll": nll.item(), "recon": rec.item()}


@dataclass(frozen=True)
class DensityEnsembleConfig(DensityConfig):
    members: int = 3
    """Density runs averaged: rho = (1/K) sum_k rho_k, each of the architecture above."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.members < 1:
            raise ValueError(f"an ensemble needs >= 1 member, got {self.members}")

    def member(self) -> DensityConfig:
        return DensityConfig(**{f.name: getattr(self, f.name) for f in fields(DensityConfig)})


class DensityEnsemble(nn.Module):
    """K density runs (seeds, say) as one: rho(z | o_0, g) = (1/K) sum_k rho_k(z | o_0, g).

    The average of K mixtures of N Gaussians is one mixture of K * N, so the ensemble is a
    drop-in ``DensityNet`` for :class:`b2m.recovery.Recovery`: its components are moved from
    each member's normalised latent units into z's, and ``log_prob`` scores z directly.
    Why: the rescue under perturbation moves by 4-17 points with the density's training seed
    alone, and nothing offline tells the good seeds from the bad (see the README).
    """

    def __init__(self, cfg: DensityEnsembleConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.members = nn.ModuleList(DensityNet(cfg.member()) for _ in range(cfg.members))

    def features(self, o0: torch.Tensor) -> list[torch.Tensor]:
        return [m.features(o0) for m in self.members]  # K x (B, C, s, s)

    def mixture_params(self, fmaps: list[torch.Tensor], g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        means, var, logits = [], [], []
        for m, fmap in zip(self.members, fmaps):
            mu, v, lg = m.mixture_params(fmap, g)  # in m's units u = (z - z_mean) / z_scale
            means.append(m.z_mean + m.z_scale * mu)
            var.append(m.z_scale ** 2 * v)
            logits.append(torch.log_softmax(lg, -1) - math.log(len(self.members)))  # weights 1/K each
        return torch.cat(means, 1), torch.cat(var, 1), torch.cat(logits, 1)  # (B, K * N, d), ..., (B, K * N)

    def forward(self, o0: torch.Tensor, g: torch.Tensor, repeat: int = 1) -> tuple[D.MixtureSameFamily, None]:
        """As :meth:`DensityNet.forward`, without a reconstruction; the mixture is over z itself."""
        fmaps = [f.repeat_interleave(repeat, 0) for f in self.features(o0)]
        return make_mixture(*self.mixture_params(fmaps, g)), None

    def log_prob(self, mix: D.MixtureSameFamily, z: torch.Tensor) -> torch.Tensor:
        return mix.log_prob(z)
