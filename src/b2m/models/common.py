"""Pieces shared by the models: image checks, the paper's plain conv trunk and diagonal-Gaussian mixtures."""

from __future__ import annotations

import numpy as np
import torch
from torch import distributions as D
from torch import nn
from torch.nn import functional as F


def as_image_batch(images, image_size: int) -> torch.Tensor:
    """Validate and convert images to a float batch (B, 3, H, W) in [0, 1], channels_last.

    Accepts (H, W, 3) or (B, H, W, 3), as uint8 in [0, 255] or float in [0, 1], numpy or
    torch. Anything else raises a ValueError naming what was expected.
    """
    x = torch.as_tensor(np.asarray(images) if not isinstance(images, torch.Tensor) else images)
    expected = f"(B, {image_size}, {image_size}, 3) or ({image_size}, {image_size}, 3) uint8 (or float in [0, 1])"
    if x.ndim == 3:
        x = x.unsqueeze(0)
    if x.ndim != 4 or tuple(x.shape[1:]) != (image_size, image_size, 3):
        raise ValueError(f"image batch has shape {tuple(x.shape)}; expected {expected}")
    if x.dtype == torch.uint8:
        x = x.float().div_(255.0)
    elif x.dtype in (torch.float32, torch.float64, torch.float16):
        x = x.float()
        if not torch.isfinite(x).all():
            raise ValueError("image contains NaN or inf values; expected finite pixels")
        lo, hi = float(x.min()), float(x.max())
        if lo < 0.0 or hi > 1.0:  # most often a float image still in [0, 255], which would read as saturated white
            raise ValueError(f"float image has values in [{lo:g}, {hi:g}]; expected [0, 1]: pass uint8 pixels, "
                             "or divide a 0-255 float image by 255")
    else:
        raise ValueError(f"image dtype is {x.dtype}; expected {expected}")
    return x.permute(0, 3, 1, 2).contiguous(memory_format=torch.channels_last)  # (B, 3, H, W)


def fp32_head():
    """A region where bf16 autocast is off: heads and losses stay fp32 when the trunk trains in bf16.

    The encoder's z must resolve millimetres over a ~0.5 m workspace, finer than bf16's
    8-bit mantissa; the heads cost little next to the convolutions, which is where bf16
    (AMX on this CPU) pays. A no-op outside autocast.
    """
    return torch.autocast("cpu", enabled=False)


def trunk_strides(image_size: int, n_layers: int = 5, target: int = 6) -> list[int]:
    """Strides for the paper's 5 conv layers (k3, no padding), adapted to the image size.

    At 224 px the paper's five stride-2 layers end on a 6x6 map. A layer keeps stride 2
    only while the map can still end at least ``target`` wide; at 64 px that gives
    strides (2, 2, 1, 1, 1) and a 9x9 map, instead of a 1x1 map that would lose where
    the gripper is.
    """
    strides, s = [], image_size
    for k in range(n_layers):
        rest = n_layers - k - 1
        if (s - 3) // 2 + 1 - 2 * rest >= target:
            strides.append(2)
            s = (s - 3) // 2 + 1
        else:
            strides.append(1)
            s = s - 2
    return strides


def trunk_out_size(image_size: int) -> int:
    s = image_size
    for st in trunk_strides(image_size):
        s = (s - 3) // st + 1
    return s


def conv_trunk(image_size: int, channels: int = 64, last_channels: int = 8) -> nn.Sequential:
    """3 -> 64 -> 64 -> 64 -> 64 -> 8 channels, kernel 3, no padding, ReLU, no norm layers."""
    chans = [3, channels, channels, channels, channels, last_channels]
    layers: list[nn.Module] = []
    for cin, cout, st in zip(chans[:-1], chans[1:], trunk_strides(image_size)):
        layers += [nn.Conv2d(cin, cout, 3, stride=st), nn.ReLU()]
    return nn.Sequential(*layers)


def elu_variance(x: torch.Tensor, floor: float) -> torch.Tensor:
    """The authors' parametrisation of a mixture's variances: ELU + 1 + 1e-5 (a variance, not a std), plus a floor."""
    return (F.elu(x) + 1 + 1e-5).clamp_min(floor)


def make_mixture(means: torch.Tensor, var: torch.Tensor, logits: torch.Tensor) -> D.MixtureSameFamily:
    """Diagonal-Gaussian mixture: means, var (B, N, d), logits (B, N).

    Without torch's argument validation: var is floored, so the parameters are valid by
    construction, and a NaN latent must reach the recovery's NaN check (a zero action and a
    flag) rather than raise mid-episode. The checks also cost 0.11 of act()'s 0.72 ms gradient.
    """
    comp = D.Independent(D.Normal(means, var.sqrt(), validate_args=False), 1, validate_args=False)
    return D.MixtureSameFamily(D.Categorical(logits=logits, validate_args=False), comp, validate_args=False)
