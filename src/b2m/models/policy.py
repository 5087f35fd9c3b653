"""The behaviour-cloning policy: image (+ gripper state) -> [dx, dy, dz, gripper].

Two backbones: the paper's ResNet18 (from scratch, or from a local torchvision-format
weights file) and a small CNN. Two xyz heads: the paper's deterministic one, trained with
MSE, and (b2m's, ``action_modes`` >= 2) a Gaussian mixture trained on its NLL, for
demonstrations that leave the same image in several directions, which MSE averages. The
action normaliser is a buffer of the module, so it is saved and loaded with the weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import torch
from torch import distributions as D
from torch import nn
from torch.nn import functional as F

from b2m.models.common import as_image_batch, elu_variance, fp32_head, make_mixture

Backbone = Literal["cnn", "resnet18"]


@dataclass(frozen=True)
class PolicyConfig:
    image_size: int = 64
    """Input image side in pixels."""
    backbone: Backbone = "cnn"
    """'cnn' (small CNN) or 'resnet18' (the paper's backbone, trained from scratch)."""
    use_gripper: bool = True
    """Feed the gripper state to the head beside the image features."""
    hidden: int = 64
    """Units of each of the head's two hidden layers (the paper: 64-64)."""
    action_modes: int = 1
    """Modes of the xyz head: 1, the paper's deterministic head (MSE); K >= 2, a mixture of K diagonal Gaussians over
    normalised xyz (NLL), which acts on the mean of its most probable mode (b2m's)."""
    var_floor: float = 1e-3
    """Lower bound on each mode's variance, in normalised action units (action_modes >= 2 only)."""
    act_on: Literal["mode", "mean"] = "mode"
    """With action_modes >= 2: act on the mean of the most probable mode ('mode') or on the mixture's mean ('mean',
    what an MSE head estimates; for ablations: docs/results.md, "A mixture head for the BC")."""

    def __post_init__(self) -> None:
        if self.action_modes < 1:
            raise ValueError(f"action_modes must be >= 1 (1: the paper's MSE head), got {self.action_modes}")
        if self.act_on not in ("mode", "mean"):
            raise ValueError(f"act_on must be 'mode' or 'mean', got {self.act_on!r}")

    @property
    def head_outputs(self) -> int:
        """Raw outputs: xyz and the gripper logit (1 mode); K means, K variances and K logits of xyz, then it."""
        k = self.action_modes
        return 4 if k == 1 else 7 * k + 1


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return F.relu(out + (x if self.downsample is None else self.downsample(x)))


class ResNet18(nn.Module):
    """torchvision's resnet18 layout (conv1..layer4 + global pool), names kept for its weights."""

    out_dim = 512

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        cfg = [(64, 64, 1), (64, 128, 2), (128, 256, 2), (256, 512, 2)]
        for i, (cin, cout, st) in enumerate(cfg, 1):
            setattr(self, f"layer{i}", nn.Sequential(BasicBlock(cin, cout, st), BasicBlock(cout, cout, 1)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(F.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return torch.flatten(F.adaptive_avg_pool2d(x, 1), 1)  # (B, 512)

    def load_torchvision_weights(self, path: str | Path) -> None:
        """Load a local torchvision resnet18 state dict saved as .safetensors (see :func:`read_torchvision_weights`)."""
        self.load_state_dict(read_torchvision_weights(path))


def read_torchvision_weights(path: str | Path) -> dict[str, torch.Tensor]:
    """A local torchvision resnet18 state dict saved as .safetensors, checked against :class:`ResNet18` (fc.* is
    dropped). Never a pickle.

    The weights expect ImageNet-normalised inputs: pair them with ``BCPolicy.set_normalizer(..., imagenet=True)``.
    To make such a file where torchvision is installed: ``safetensors.torch.save_file(
    torchvision.models.resnet18(weights="IMAGENET1K_V1").state_dict(), "resnet18.safetensors")``.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    path = Path(path)
    if path.suffix != ".safetensors":
        raise ValueError(f"{path}: weights must be a .safetensors file (b2m never unpickles .pth files)")
    try:
        state = {k: v for k, v in load_file(path).items() if not k.startswith("fc.")}
    except (OSError, SafetensorError) as e:
        raise ValueError(f"{path}: not a readable safetensors file ({e})") from None
    want = ResNet18().state_dict()
    missing, unexpected = sorted(set(want) - set(state)), sorted(set(state) - set(want))
    shapes = [k for k in want.keys() & state.keys() if want[k].shape != state[k].shape]
    if missing or unexpected or shapes:
        raise ValueError(f"{path}: not a torchvision resnet18 state dict (missing {missing[:3]}, unexpected "
                         f"{unexpected[:3]}, other shapes {shapes[:3]})")
    return state


class SmallCNN(nn.Module):
    """Four stride-2 conv layers with batch norm, then the 4x4 map flattened.

    Flattening (not global pooling) keeps where things are in the image, which is what a
    policy that must reach an object needs.
    """

    out_dim = 32 * 4 * 4

    def __init__(self) -> None:
        super().__init__()
        chans = [3, 32, 64, 128, 128]
        layers: list[nn.Module] = []
        for cin, cout in zip(chans[:-1], chans[1:]):
            layers += [nn.Conv2d(cin, cout, 3, 2, 1), nn.BatchNorm2d(cout), nn.ReLU()]
        self.net = nn.Sequential(*layers)
        self.squeeze = nn.Sequential(nn.Conv2d(128, 32, 1), nn.ReLU())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        f = self.squeeze(F.adaptive_avg_pool2d(self.net(x), 4))  # (B, 32, 4, 4)
        return torch.flatten(f, 1)  # (B, 512)


BACKBONES: dict[str, type[nn.Module]] = {"cnn": SmallCNN, "resnet18": ResNet18}
IMAGENET_MEAN, IMAGENET_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)  # RGB, of pixels in [0, 1]


class BCPolicy(nn.Module):
    def __init__(self, cfg: PolicyConfig) -> None:
        super().__init__()
        if cfg.backbone not in BACKBONES:
            raise ValueError(f"unknown backbone {cfg.backbone!r}; choose one of {sorted(BACKBONES)}")
        self.cfg = cfg
        self.backbone = BACKBONES[cfg.backbone]()
        din = self.backbone.out_dim + (1 if cfg.use_gripper else 0)
        self.head = nn.Sequential(nn.Linear(din, cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU(),
                                  nn.Linear(cfg.hidden, cfg.head_outputs))
        if cfg.action_modes > 1:
            self._spread_modes()
        # Normaliser of the xyz targets, fitted on the training actions and saved with the weights.
        self.register_buffer("act_mean", torch.zeros(3))
        self.register_buffer("act_std", torch.ones(3))
        self.register_buffer("img_mean", torch.full((1, 3, 1, 1), 0.5))
        self.register_buffer("img_std", torch.full((1, 3, 1, 1), 0.25))

    @torch.no_grad()
    def _spread_modes(self) -> None:
        # Modes that start together stay together: with every mean near 0 and unit variances,
        # the nearest mode takes all of the data, the others' weights go to 0, and nothing
        # pulls them apart again (the two-direction toy of tests/test_models.py mostly stood
        # still that way). So the means start spread over the normalised actions' range, N(0, 1), and
        # the variances at 1/4 (ELU(x) + 1 = e^x for x < 0).
        k, last = self.cfg.action_modes, self.head[-1]
        last.bias[:3 * k].normal_()
        last.bias[3 * k:6 * k].fill_(math.log(0.25))

    def set_normalizer(self, actions_xyz: torch.Tensor, images: torch.Tensor | None = None,
                       imagenet: bool = False) -> None:
        """Fit the action normaliser, and the image one on ``images`` (N, 3, H, W) float, or take ImageNet's
        statistics (``imagenet``: for ImageNet-pretrained weights, which the authors fed ImageNet-normalised frames)."""
        self.act_mean.copy_(actions_xyz.mean(0))
        self.act_std.copy_(actions_xyz.std(0).clamp_min(1e-4))
        if imagenet:
            self.img_mean.copy_(torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1))
            self.img_std.copy_(torch.tensor(IMAGENET_STD).view(1, 3, 1, 1))
        elif images is not None:
            self.img_mean.copy_(images.mean((0, 2, 3), keepdim=True))
            self.img_std.copy_(images.std((0, 2, 3), keepdim=True).clamp_min(1e-3))

    def forward(self, x: torch.Tensor, gripper: torch.Tensor | None = None) -> torch.Tensor:
        """x: (B, 3, H, W) in [0, 1]; gripper: (B, 1). Returns raw (B, head_outputs): normalised xyz (or its mixture's
        parameters), then the gripper logit last."""
        f = self.backbone((x - self.img_mean) / self.img_std).to(self.head[0].weight.dtype)  # back from bf16
        if self.cfg.use_gripper:
            if gripper is None:
                raise ValueError("this policy was trained with the gripper state; pass gripper (B, 1)")
            f = torch.cat([f, gripper.float().view(-1, 1)], 1)
        with fp32_head():
            return self.head(f)

    def xyz_mixture(self, raw: torch.Tensor) -> D.MixtureSameFamily:
        """The mixture over normalised xyz of raw outputs (B, 7K + 1), for ``action_modes`` K >= 2."""
        k = self.cfg.action_modes
        if k == 1:
            raise ValueError("a policy with action_modes=1 predicts xyz itself, not a mixture")
        B = raw.shape[0]
        means = raw[:, :3 * k].view(B, k, 3)
        var = elu_variance(raw[:, 3 * k:6 * k], self.cfg.var_floor).view(B, k, 3)
        return make_mixture(means, var, raw[:, 6 * k:7 * k])

    def xyz(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw outputs -> the normalised xyz acted on (B, 3): the head's, or the mean of the most probable mode (or,
        with ``act_on="mean"``, the mixture's mean).

        The mode, not the mixture's mean: the mean of two ways round the object is the way
        through it, which is what an MSE head learns. (Measured on b2m's data, both are far
        worse than the MSE head itself: docs/results.md, "A mixture head for the BC".)
        """
        if self.cfg.action_modes == 1:
            return raw[:, :3]
        return self.acted_xyz(self.xyz_mixture(raw))

    def acted_xyz(self, mix: D.MixtureSameFamily) -> torch.Tensor:
        """The normalised xyz (B, 3) a mixture head acts on: its most probable mode's mean, or with
        ``act_on="mean"`` the mixture's mean."""
        if self.cfg.act_on == "mean":
            return mix.mean
        best = mix.mixture_distribution.logits.argmax(-1)  # (B,)
        return mix.component_distribution.mean[torch.arange(len(best)), best]  # (B, 3)

    def to_action(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw outputs (B, head_outputs) -> env actions (B, 4): xyz in metres, gripper probability."""
        xyz = self.xyz(raw) * self.act_std + self.act_mean
        return torch.cat([xyz, torch.sigmoid(raw[:, -1:])], 1)

    @torch.no_grad()
    def predict(self, images, gripper=None) -> torch.Tensor:
        x = as_image_batch(images, self.cfg.image_size)
        g = None if gripper is None else torch.as_tensor(gripper, dtype=torch.float32).view(-1, 1)
        return self.to_action(self(x, g))


def bc_loss(policy: BCPolicy, raw: torch.Tensor, actions: torch.Tensor, xyz_weight: float, gripper_weight: float,
            gripper_loss: Literal["bce", "mse"] = "bce") -> tuple[torch.Tensor, dict[str, float]]:
    """MSE on normalised xyz (the NLL of the mixture, with ``action_modes`` >= 2) plus BCE (or MSE) on the gripper
    bit, all averaged over the batch. ``xyz_mse`` is logged for both heads: that of the xyz acted on."""
    target = (actions[:, :3] - policy.act_mean) / policy.act_std
    if policy.cfg.action_modes == 1:
        l_xyz = F.mse_loss(raw[:, :3], target)
        logs: dict[str, float] = {"xyz_mse": l_xyz.item()}
    else:
        mix = policy.xyz_mixture(raw)  # built once: the NLL and the logged error of the xyz acted on
        l_xyz = -mix.log_prob(target).mean()
        logs = {"xyz_mse": F.mse_loss(policy.acted_xyz(mix), target).item(), "xyz_nll": l_xyz.item()}
    g = actions[:, 3:4]
    if gripper_loss == "bce":
        l_g = F.binary_cross_entropy_with_logits(raw[:, -1:], g)
    else:
        l_g = F.mse_loss(torch.sigmoid(raw[:, -1:]), g)
    loss = xyz_weight * l_xyz + gripper_weight * l_g
    return loss, {**logs, "gripper": l_g.item()}
