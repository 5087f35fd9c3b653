"""One frozen dataclass per command, parsed by tyro. Values are checked in ``__post_init__``."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import tyro

from b2m.envs import ALLOWED_IMAGE_SIZES, TASKS, check_task
from b2m.experts.teleop import TeleopNoiseConfig


def _check_env_fields(image_size: int, lag_tau: float) -> None:
    if image_size not in ALLOWED_IMAGE_SIZES:
        raise ValueError(f"--image-size must be one of {ALLOWED_IMAGE_SIZES}, got {image_size}")
    if lag_tau < 0:
        raise ValueError(f"--lag-tau must be >= 0, got {lag_tau}")


MAX_VIA_RADIUS = 0.15  # m; farther out the way in from a via point crosses most of the table

# The calibration quantiles of a BC run: `b2m calibrate policy` recomputes its thresholds at other values of
# these without retraining (fields of both TrainPolicyConfig and CalibratePolicyConfig).
GRIPPER_QUANTILES = ("gripper_quantile", "release_quantile", "release_open_quantile")


def _check_fraction(name: str, v: float) -> None:
    if not 0 <= v < 1:
        raise ValueError(f"{name} must be in [0, 1), got {v}")


def _check_step_std(name: str, v: float) -> None:
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be a finite std >= 0 (metres per step and axis), got {v}")


def to_json_dict(cfg: Any, path: Callable[[Path], str] = str) -> dict[str, Any]:
    """A JSON-ready dict of a config dataclass (paths as ``path(p)``: strings as given by default)."""

    def conv(v: Any) -> Any:
        if isinstance(v, Path):
            return path(v)
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        return v

    return conv(asdict(cfg))


@dataclass(frozen=True)
class CollectDemosConfig:
    """Collect scripted teleoperation-like demonstrations of a task."""

    task: str = "pick-and-drop"
    """Task name (see `b2m tasks`)."""
    episodes: int | None = None
    """Demonstrations to keep; default follows the paper: 120 for pick-and-drop, 60 for push."""
    seed: int = 0
    """Seed of the run: episode i uses env seed `seed * 100003 + i`."""
    out: Path = Path("data/pick-and-drop.hdf5")
    """Output HDF5 file."""
    overwrite: bool = False
    """Replace `out` if it exists."""
    keep_failures: bool = False
    """Keep failed demonstrations (by default they are left out and counted)."""
    image_size: int = 64
    """Camera image side in pixels (64, 96 or 128)."""
    lag_tau: float = 0.05
    """Velocity-lag time constant of the arm in seconds (0 disables)."""
    valid_fraction: float = 0.2
    """Fraction of episodes put in mask/valid."""
    noise: TeleopNoiseConfig = field(default_factory=TeleopNoiseConfig)
    """Teleoperation imperfections of the demonstrator."""
    inject_noise: float = 0.0
    """Noise injection (b2m's option, DART: Laskey et al., 2017): the env executes each demonstrator step plus zero-mean
    Gaussian noise of this std in metres per axis, and the dataset records the step the demonstrator sent, so that BC
    sees off-course states labelled with the demonstrator's correction. 0: none (the paper's data)."""
    via_radius: float = 0.0
    """Approaches from every side (b2m's option, pick-and-drop only): the demonstrator first passes over a point this far
    from the cylinder in metres, at a bearing drawn uniformly around it, and comes in from there. 0: straight in from home
    (the paper's data)."""

    def __post_init__(self) -> None:
        check_task(self.task)
        if self.episodes is None:
            object.__setattr__(self, "episodes", {"pick-and-drop": 120, "push": 60}[self.task])
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        _check_step_std("--inject-noise", self.inject_noise)
        if not 0.0 <= self.via_radius <= MAX_VIA_RADIUS:
            raise ValueError(f"--via-radius must be in [0, {MAX_VIA_RADIUS}] m (0 = straight in), got {self.via_radius}")
        if self.via_radius and self.task != "pick-and-drop":
            raise ValueError(f"--via-radius is a pick-and-drop option; drop it for task {self.task!r}")
        _check_env_fields(self.image_size, self.lag_tau)
        _check_fraction("--valid-fraction", self.valid_fraction)

    def env_kwargs(self) -> dict[str, Any]:
        return {"image_size": self.image_size, "lag_tau": self.lag_tau}


@dataclass(frozen=True)
class CollectExploreConfig:
    """Collect task-agnostic exploration data D' for the encoder."""

    episodes: int = 6
    """Exploration episodes (the paper: 6 trajectories)."""
    steps_per_episode: int = 800
    """Steps per episode: 6 x 800 = 4800 steps. The paper had 1741; more data measured better (docs/results.md)."""
    seed: int = 0
    """Seed of the run."""
    out: Path = Path("data/explore.hdf5")
    """Output HDF5 file."""
    overwrite: bool = False
    """Replace `out` if it exists."""
    image_size: int = 64
    """Camera image side in pixels (64, 96 or 128)."""
    lag_tau: float = 0.05
    """Velocity-lag time constant of the arm in seconds (0 disables)."""
    object_prob: float = 0.3
    """Probability that a waypoint goes down to the object, to touch and move it."""
    carry_prob: float = 0.0
    """b2m's (0: off, the default data): probability that a waypoint is a deliberate grasp of the
    object, which is then carried through 2-4 random waypoints, so that D' shows it in hand."""
    valid_fraction: float = 0.2
    """Fraction of episodes put in mask/valid (at least one)."""

    def __post_init__(self) -> None:
        if self.episodes < 2:
            raise ValueError(f"--episodes must be >= 2 (one is held out for validation), got {self.episodes}")
        if self.steps_per_episode < 4:
            raise ValueError(f"--steps-per-episode must be >= 4, got {self.steps_per_episode}")
        _check_env_fields(self.image_size, self.lag_tau)
        _check_fraction("--valid-fraction", self.valid_fraction)
        if not 0 <= self.object_prob <= 1:
            raise ValueError(f"--object-prob must be in [0, 1], got {self.object_prob}")
        if not 0 <= self.carry_prob <= 1:
            raise ValueError(f"--carry-prob must be in [0, 1], got {self.carry_prob}")

    def env_kwargs(self) -> dict[str, Any]:
        return {"image_size": self.image_size, "lag_tau": self.lag_tau}


@dataclass(frozen=True)
class InspectConfig:
    """Summarise a dataset and write a contact sheet (PNG) and a GIF of one episode beside it."""

    path: tyro.conf.Positional[Path]
    """The HDF5 dataset."""
    episode: int = 0
    """Index of the episode to animate."""


TASK_NAMES = tuple(TASKS)


PRECISIONS = ("auto", "bf16", "fp32")


def _check_train(steps: int, batch_size: int, lr: float, eval_every: int, precision: str, warmup_steps: int = 0) -> None:
    if precision not in PRECISIONS:
        raise ValueError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if steps < 1:
        raise ValueError(f"--steps must be >= 1, got {steps}")
    if batch_size < 1:
        raise ValueError(f"--batch-size must be >= 1, got {batch_size}")
    if not lr > 0:
        raise ValueError(f"--lr must be > 0, got {lr}")
    if eval_every < 1:
        raise ValueError(f"--eval-every must be >= 1, got {eval_every}")
    if not 0 <= warmup_steps < steps:
        raise ValueError(f"--warmup-steps must be in [0, --steps), got {warmup_steps} (--steps {steps})")


ENCODER_SELECT_ON = ("loss", "equivariance")


@dataclass(frozen=True)
class TrainEncoderConfig:
    """Train the equivariant encoder E on task-agnostic exploration data."""

    data: Path = Path("data/explore.hdf5")
    """Exploration dataset (from `b2m collect explore`)."""
    out: Path = Path("runs/encoder")
    """Run folder."""
    steps: int = 3000
    """Optimiser steps."""
    batch_size: int = 64
    """Transition pairs per step (the paper: 64)."""
    lr: float = 1e-3
    """Adam learning rate (the paper: 1e-3), cosine-decayed to a tenth."""
    warmup_steps: int = 0
    """b2m's (0: none, the paper's): ramp the lr up linearly over this many first steps. The trunk has no
    normalisation layers, and at the full lr from step 1 whole channels stop firing on every image (7 of the fifth
    layer's 8 in encoder seed 1's kept checkpoint, 2 with 200 steps of warmup, which still rescued less in closed
    loop); see docs/results.md, "Dead channels in the encoder"."""
    max_horizon: int = 3
    """T is drawn uniformly from {1, ..., max_horizon} (the paper: 3)."""
    anchor_weight: float = 1.0
    """Weight of the anchor term mean ||E(o_0)||^2."""
    augment_shift: int = 0
    """Random-shift augmentation in pixels (the paper: none, the default): both frames of a pair get the same shift,
    each anchor its own. 2 gave a more accurate encoder on two seeds (residual 20.9% and 19.3% against 22.8% and
    24.2%), with BC+R level in closed loop on one seed and worse on the other; with 4, BC+R rescued almost nothing
    after a push (docs/results.md, "A shift-augmented encoder")."""
    channels: int = 64
    """Channels of the encoder's first four conv layers (the paper: 64). 32 trains about 3x faster on a CPU and is as
    accurate offline, but BC+R lost about 10 nominal points with it (docs/results.md, "A narrower encoder")."""
    eval_every: int = 250
    """Evaluate on the valid episodes (and keep the best) every this many steps."""
    select_on: str = "equivariance"
    """What picks the kept checkpoint on the valid episodes (both are logged in metrics.json): 'equivariance' (b2m's,
    the default), the mean squared residual; 'loss', the training objective, which adds anchor_weight x mean
    ||E(o_0)||^2 of the valid episodes' first images: one image in the default D', whose error can outweigh thousands
    of residuals. With 'loss' encoder seed 2 kept its step-750 checkpoint (held-out explore median 4.90 cm, 7.5% drop
    after a push); with 'equivariance' step 2250 (2.23 cm, 22.5%); seed 0 keeps the same checkpoint with either
    (docs/results.md, "The encoder's checkpoint")."""
    precision: str = "fp32"
    """Training arithmetic: 'fp32'; 'bf16' runs the convolutions under bfloat16 autocast (heads, losses, weights and
    validation stay fp32; faster on CPUs with AMX, less accurate, see the README); 'auto': bf16 where the CPU has
    AMX, else fp32. Inference always runs in fp32."""
    seed: int = 0
    """Seed of initialisation and batch sampling."""
    resume: bool = False
    """Continue the run in `out` from its last evaluation."""
    overwrite: bool = False
    """Replace an existing run in `out`."""
    diagnose_data: tuple[Path, ...] = ()
    """Demonstration datasets on which to measure the latent error after training (task-agnosticism)."""

    def __post_init__(self) -> None:
        _check_train(self.steps, self.batch_size, self.lr, self.eval_every, self.precision, self.warmup_steps)
        if self.max_horizon < 1:
            raise ValueError(f"--max-horizon must be >= 1, got {self.max_horizon}")
        if self.anchor_weight < 0:
            raise ValueError(f"--anchor-weight must be >= 0, got {self.anchor_weight}")
        if self.channels < 1:
            raise ValueError(f"--channels must be >= 1 (the paper: 64), got {self.channels}")
        if self.augment_shift < 0:
            raise ValueError(f"--augment-shift must be >= 0 (pixels; 0: none), got {self.augment_shift}")
        if self.select_on not in ENCODER_SELECT_ON:
            raise ValueError(f"--select-on must be one of {', '.join(ENCODER_SELECT_ON)}, got {self.select_on!r}")


# The names of `b2m.models.policy.BACKBONES`, kept here so that parsing a config does not import torch
# (a test checks that the two agree).
POLICY_BACKBONES = ("cnn", "resnet18")
MAX_ACTION_MODES = 32


@dataclass(frozen=True)
class TrainPolicyConfig:
    """Train the behaviour-cloning policy on demonstrations."""

    data: Path = Path("data/pick-and-drop.hdf5")
    """Demonstration dataset (from `b2m collect demos`)."""
    out: Path = Path("runs/bc-pick-and-drop")
    """Run folder."""
    backbone: str = "cnn"
    """'cnn' (small CNN, the default: see the README) or 'resnet18' (the paper's, from scratch)."""
    pretrained: Path | None = None
    """Optional local torchvision resnet18 weights (.safetensors) for --backbone resnet18; the image normaliser then
    takes ImageNet's statistics, which those weights expect (the authors' too)."""
    shift_actions: int = 0
    """Pair each image with the action this many steps later (the paper's shifted-actions run: 1)."""
    use_gripper: bool = True
    """Feed the gripper state to the policy."""
    steps: int = 5000
    """Optimiser steps (5000: BC+R's perturbed drop rose from 13-17% at 2500 to 24-34%, see the README)."""
    batch_size: int = 64
    """Samples per step."""
    lr: float = 3e-4
    """Adam learning rate."""
    action_modes: int = 1
    """Modes of the xyz head: 1, the paper's (one action, MSE; the default); K >= 2, a mixture of K Gaussians trained
    on its NLL that acts on its most probable mode (b2m's, for demonstrations that leave one image in several
    directions). K = 5 dropped 51-55 nominal points below the MSE head, on the paper's and on `--via-radius`
    demonstrations (docs/results.md, "Beyond the paper: a mixture head for the BC")."""
    xyz_weight: float = 1.0
    """Weight of the MSE on normalised xyz (of the NLL, with --action-modes >= 2)."""
    gripper_weight: float = 1.0
    """Weight of the gripper loss."""
    gripper_loss: str = "bce"
    """'bce' or 'mse' on the gripper bit."""
    augment_shift: int = 4
    """Random-shift augmentation in pixels (the paper: none; 4 measured much better, see the README)."""
    gripper_quantile: float = 0.1
    """Calibrate the close threshold as this quantile of p(close) at held-out close moments; 0 keeps 0.5 (the authors').
    0.1 measured at least as well as 0.25 (the earlier default) in every cell, for three BC runs on evaluation seeds 3
    and 4; the default BC alone dropped 94.0% at nominal against 87.5% (benchmarks/close_quantile.py; docs/results.md,
    "How the defaults were chosen")."""
    release_quantile: float = 0.02
    """Calibrate the release threshold (used while the gripper is closed) as this quantile of p(close) over held-out
    carrying frames; 0 uses the close threshold for both."""
    release_open_quantile: float = 0.75
    """Raise the release threshold to at least this quantile of p(close) at the held-out release moments (closed,
    and the label opens), so that this fraction of them would open; 0: off (the carrying frames alone, the default
    until 2026-12-15). 0.75 left the tables' BCs as they were and raised a BC trained on noise-injected (DART)
    demonstrations from 63.5% to 92.5% at nominal, on evaluation seeds 3 and 4 (benchmarks/close_quantile.py
    --sweep open; docs/results.md, "How the defaults were chosen")."""
    ema_decay: float = 0.0
    """Validate and save an exponential moving average of the weights with this decay (e.g. 0.999; 0: off, the
    default, and the paper's). Training itself is unchanged. 0.999 measured 2-4 points better at nominal and 6 worse
    with recovery after a push (docs/results.md, "BC weight averaging")."""
    eval_every: int = 250
    """Evaluate on the valid episodes (and keep the best) every this many steps."""
    precision: str = "auto"
    """Training arithmetic: 'auto' (the default): bf16 where the CPU has AMX, else fp32; 'bf16' runs the convolutions
    under bfloat16 autocast (heads, losses, weights and validation stay fp32); 'fp32'. BC trains as well in bf16 and
    1.6x faster with AMX (the encoder and the density, whose outputs are millimetre geometry, stay fp32 by default;
    see the README). Inference always runs in fp32."""
    seed: int = 0
    """Seed of initialisation and batch sampling."""
    resume: bool = False
    """Continue the run in `out` from its last evaluation."""
    overwrite: bool = False
    """Replace an existing run in `out`."""

    def __post_init__(self) -> None:
        _check_train(self.steps, self.batch_size, self.lr, self.eval_every, self.precision)
        if self.backbone not in POLICY_BACKBONES:
            raise ValueError(f"--backbone must be one of {', '.join(POLICY_BACKBONES)}, got {self.backbone!r}")
        if self.pretrained is not None and self.backbone != "resnet18":
            raise ValueError("--pretrained applies only to --backbone resnet18")
        if self.shift_actions < 0:
            raise ValueError(f"--shift-actions must be >= 0, got {self.shift_actions}")
        if not 1 <= self.action_modes <= MAX_ACTION_MODES:
            raise ValueError(f"--action-modes must be in [1, {MAX_ACTION_MODES}] (1: the paper's MSE head), "
                             f"got {self.action_modes}")
        if self.gripper_loss not in ("bce", "mse"):
            raise ValueError(f"--gripper-loss must be 'bce' or 'mse', got {self.gripper_loss!r}")
        if self.augment_shift < 0:
            raise ValueError(f"--augment-shift must be >= 0, got {self.augment_shift}")
        _check_fraction("--gripper-quantile", self.gripper_quantile)
        _check_fraction("--release-quantile", self.release_quantile)
        _check_fraction("--release-open-quantile", self.release_open_quantile)
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"--ema-decay must be in [0, 1) (0: off; typical 0.99-0.9999), got {self.ema_decay}")


@dataclass(frozen=True)
class TrainDensityConfig:
    """Train the conditional MDN density rho(z | o_0, g) on demonstrations, with E frozen."""

    data: Path = Path("data/pick-and-drop.hdf5")
    """Demonstration dataset."""
    encoder: Path = Path("runs/encoder")
    """Run folder of the trained encoder (kept frozen)."""
    out: Path = Path("runs/density-pick-and-drop")
    """Run folder."""
    steps: int = 4000
    """Optimiser steps (4000 at lr 1e-3: the MDN learns to use o_0 only after ~2000 steps; see the README)."""
    batch_size: int = 64
    """(o_0, g, z) samples per step (the authors: 64)."""
    steps_per_episode: int = 4
    """A batch holds batch_size / steps_per_episode episodes, this many steps each: the trunk runs once per o_0."""
    lr: float = 1e-3
    """Adam learning rate, cosine-decayed (the authors: 1e-4; see the README)."""
    warmup_steps: int = 0
    """b2m's (0: none, the default): ramp the lr up linearly over this many first steps, as `b2m train encoder
    --warmup-steps` does. With 200, over density seeds 0-2 on one encoder, the paper's method rescued fewer perturbed
    episodes (24.2% against 32.2%) and the densities read o_0 less on two seeds of three (docs/results.md, "How much
    the density reads o_0")."""
    n_components: int = 10
    """Mixture components (the paper: 10)."""
    hidden: int = 16
    """Width of the two FC layers after the o_0 trunk (the paper: 16). Everything the mixture knows of o_0 passes
    through the first, and on the AVX2 AMD's eight 16-unit densities only 1-6 of its units ever fired (`b2m diagnose
    density`). 64 (b2m's variant, `--preset paper-hidden64`) makes every density read o_0, raises the OOD AUROC and
    the nominal drop rate, and with density seed 0 rescued far more after a push; but over density seeds 0-4 it
    rescued less after a push (30.5% against 35.4%; docs/results.md, "The density's o_0 trunk"), so the default
    stays the paper's."""
    recon_weight: float = 1.0
    """Weight of the o_0 reconstruction loss; 0 drops the decoder."""
    var_floor: float = 1e-3
    """Floor on each component variance (normalised latent units)."""
    phases: int = 2
    """Gripper contexts of the density: 2 = open / closed (the paper's); 3 = open before the first close / closed /
    open after a release (b2m's variant: the frames after a release no longer count for the open gripper's approach)."""
    o0_mean_image: bool = False
    """Centre o_0 on the per-pixel mean of the training first images instead of on 0.5 (b2m's variant, not the
    default: the MDN learns to read o_0 on more seeds, with a better valid NLL and AUROC, but it rescued about
    half as many perturbed episodes; see docs/results.md, "A density that reads o_0 sooner")."""
    calibration_quantile: float = 0.02
    """eps is calibrated as this quantile of log rho over held-out demonstration latents. 0.02 (the issue's 0.05 until
    2026-12-14) measured better on evaluation seeds 3-6, disjoint from the tables': summed over the five BC+R cells
    221.5 points against 214.2, perturbed drop 29.8% against 24.8%, nominal 91.0% against 88.0%; 0.01 was level in
    the sum (224.2) with less rescue after a push (23.5%) (benchmarks/eps_quantile.py; docs/results.md, "How the
    defaults were chosen")."""
    eval_every: int = 250
    """Evaluate the valid NLL (and keep the best) every this many steps."""
    precision: str = "fp32"
    """Training arithmetic: 'fp32'; 'bf16' runs the convolutions under bfloat16 autocast (heads, losses, weights and
    validation stay fp32; faster on CPUs with AMX, less accurate, see the README); 'auto': bf16 where the CPU has
    AMX, else fp32. Inference always runs in fp32."""
    seed: int = 0
    """Seed of initialisation and batch sampling."""
    resume: bool = False
    """Continue the run in `out` from its last evaluation."""
    overwrite: bool = False
    """Replace an existing run in `out`."""

    def __post_init__(self) -> None:
        _check_train(self.steps, self.batch_size, self.lr, self.eval_every, self.precision, self.warmup_steps)
        if not 1 <= self.steps_per_episode <= self.batch_size:
            raise ValueError(f"--steps-per-episode must be in [1, --batch-size], got {self.steps_per_episode}")
        if self.n_components < 1:
            raise ValueError(f"--n-components must be >= 1, got {self.n_components}")
        if self.hidden < 1:
            raise ValueError(f"--hidden must be >= 1 (the paper's and the default: 16), got {self.hidden}")
        if self.recon_weight < 0:
            raise ValueError(f"--recon-weight must be >= 0, got {self.recon_weight}")
        if not 0 < self.calibration_quantile < 1:
            raise ValueError(f"--calibration-quantile must be in (0, 1), got {self.calibration_quantile}")
        if not self.var_floor > 0:
            raise ValueError(f"--var-floor must be > 0, got {self.var_floor}")
        if self.phases not in (2, 3):
            raise ValueError(f"--phases must be 2 (open / closed) or 3 (open before / closed / open after), got {self.phases}")


@dataclass(frozen=True)
class EnsembleDensityConfig:
    """Average density runs (seeds, say) into one density run: rho = (1/K) sum_k rho_k."""

    members: tuple[Path, ...] = ()
    """Density run folders (from `b2m train density`) of one architecture, all fitted to the latents of --encoder."""
    data: Path = Path("data/pick-and-drop.hdf5")
    """The demonstrations they were fitted to: their held-out episodes calibrate eps for the ensemble."""
    encoder: Path = Path("runs/encoder")
    """Run folder of the encoder the members were fitted with."""
    out: Path = Path("runs/density-ensemble")
    """Run folder of the ensemble (a density run: pass it to `b2m eval --density`)."""
    keep: int | None = None
    """Average only this many members, those with the best valid NLL on --data's held-out episodes (default: all).
    Train more seeds than you keep: a seed whose MDN never learned to read o_0 blurs the average (docs/results.md,
    "Choosing the members")."""
    calibration_quantile: float = 0.05
    """eps is calibrated as this quantile of the ensemble's log rho over held-out demonstration latents. 0.05, not the
    single density's 0.02: with the tangent blend on evaluation seeds 3-6 (disjoint from the tables'), the best 3 of 5
    seeds summed 244.8 points over the five BC+R cells at 0.05 against 232.2 at 0.02, perturbed drop 39.2% against
    31.5% (nominal 89.5% against 93.0%) (benchmarks/eps_quantile.py --density-suffix=-ensemble; docs/results.md)."""
    overwrite: bool = False
    """Replace an existing run in `out`."""

    def __post_init__(self) -> None:
        if len(self.members) < 2:
            raise ValueError(f"--members needs at least 2 density run folders, got {len(self.members)}")
        if self.keep is not None and not 2 <= self.keep <= len(self.members):
            raise ValueError(f"--keep must be between 2 and the number of --members ({len(self.members)}), got {self.keep}")
        if len(set(map(str, self.members))) != len(self.members):
            raise ValueError("--members lists a run folder twice; each member must be a different run")
        if not 0 < self.calibration_quantile < 1:
            raise ValueError(f"--calibration-quantile must be in (0, 1), got {self.calibration_quantile}")


@dataclass(frozen=True)
class CalibratePolicyConfig:
    """Recompute a trained BC run's gripper thresholds on its held-out episodes, without retraining."""

    run: tyro.conf.Positional[Path]
    """Run folder of the policy (from `b2m train policy`); its config.json gets the new thresholds."""
    data: Path | None = None
    """The demonstrations it was trained on (default: the path its config.json names)."""
    gripper_quantile: float = TrainPolicyConfig.gripper_quantile
    """As `b2m train policy --gripper-quantile` (default: that command's)."""
    release_quantile: float = TrainPolicyConfig.release_quantile
    """As `b2m train policy --release-quantile` (default: that command's)."""
    release_open_quantile: float = TrainPolicyConfig.release_open_quantile
    """As `b2m train policy --release-open-quantile` (default: that command's)."""

    def __post_init__(self) -> None:
        _check_fraction("--gripper-quantile", self.gripper_quantile)
        _check_fraction("--release-quantile", self.release_quantile)
        _check_fraction("--release-open-quantile", self.release_open_quantile)


@dataclass(frozen=True)
class CalibrateDensityConfig:
    """Recompute a trained density run's eps (and eta) on its held-out episodes, without retraining."""

    run: tyro.conf.Positional[Path]
    """Run folder of the density (from `b2m train density` or `b2m ensemble`); its config.json gets the new values."""
    data: Path | None = None
    """The demonstrations it was fitted to (default: the path its config.json names)."""
    encoder: Path | None = None
    """The encoder it was fitted with (default: the run its config.json names; checked against the recorded digest)."""
    quantile: float | None = None
    """eps is this quantile of held-out log rho. Default: the default of the command that made the run (`b2m train
    density`'s 0.02, `b2m ensemble`'s 0.05), whatever quantile the run was trained with."""
    trim_episodes: int = 0
    """Leave out the K held-out episodes that hold the most steps below eps, one at a time, before taking the
    quantile (b2m's, not training's: eps is over every held-out episode there). Training warns when one episode
    holds most of them; see docs/results.md, "Where eps comes from"."""

    def __post_init__(self) -> None:
        if self.quantile is not None and not 0 < self.quantile < 1:
            raise ValueError(f"--quantile must be in (0, 1), got {self.quantile}")
        if self.trim_episodes < 0:
            raise ValueError(f"--trim-episodes must be >= 0 (0: every held-out episode counts), got {self.trim_episodes}")


@dataclass(frozen=True)
class DiagnoseEncoderConfig:
    """Measure a trained encoder: equivariance residual, latent error vs ground truth, latent map."""

    run: tyro.conf.Positional[Path]
    """Run folder of the encoder."""
    data: tuple[Path, ...] = (Path("data/explore.hdf5"),)
    """Datasets to measure on: explore data (its valid episodes) and/or demonstrations (all episodes)."""
    out: Path | None = None
    """Where to write diagnostics.json and the plot (default: the run folder)."""


@dataclass(frozen=True)
class DiagnoseDensityConfig:
    """Measure a trained density: valid NLL, how much it reads o_0, dead trunk channels, OOD AUROC, recovery alone."""

    run: tyro.conf.Positional[Path]
    """Run folder of the density (from `b2m train density` or `b2m ensemble`)."""
    data: Path | None = None
    """The demonstrations it was fitted to, measured on their held-out episodes (default: the path its config.json
    names)."""
    encoder: Path | None = None
    """The encoder it was fitted with (default: the run its config.json names; checked against the recorded digest)."""
    probes: int = 100
    """States rebuilt in the env (b2m's own tasks only): the OOD AUROC over 2x this many pairs of a demonstrated
    state and the same state displaced 5-15 cm, recovery alone from this many displaced states (the counts of
    benchmarks/bench_method.py). 0: no env probes."""
    seed: int = 0
    """Seed of the probe states."""
    out: Path | None = None
    """Where to write diagnostics.json and the plots (default: the run folder)."""

    def __post_init__(self) -> None:
        if self.probes < 0:
            raise ValueError(f"--probes must be >= 0 (0: no env probes), got {self.probes}")


@dataclass(frozen=True)
class ScoreConfig:
    """Score every step of a dataset with log rho and rho_bar: an OOD monitor for logged episodes."""

    data: Path = Path("data/pick-and-drop.hdf5")
    """A b2m HDF5 file: demonstrations, or your own logged rollouts in the same layout."""
    encoder: Path = Path("runs/encoder")
    """Run folder of the encoder."""
    density: Path = Path("runs/density-pick-and-drop")
    """Run folder of a density trained on that encoder's latents."""
    out: Path = Path("results/score")
    """Folder for scores.json (per episode and per step) and log_rho.png."""
    eps: float | None = None
    """Gate offset; default: calibrated on the density's held-out demonstrations."""
    tau: float | None = None
    """Gate temperature; default 0.5."""
    gate_persist: int = 1
    """The gate reads the highest log rho of the last this many steps (as `b2m eval --gate-persist`); 1: this step's."""
    gate_hysteresis: float = 0.0
    """Nats of hysteresis of the gate, as `b2m eval --gate-hysteresis`; 0: none."""
    gate_release: int = 1
    """Steps on the data in a row before recovery hands back, as `b2m eval --gate-release`; 1: this step's."""
    plot_episodes: int = 8
    """Episodes drawn in log_rho.png."""

    def __post_init__(self) -> None:
        if self.tau is not None and not self.tau > 0:
            raise ValueError(f"--tau must be > 0, got {self.tau}")
        if self.gate_persist < 1:
            raise ValueError(f"--gate-persist must be >= 1 (steps), got {self.gate_persist}")
        if not self.gate_hysteresis >= 0:
            raise ValueError(f"--gate-hysteresis must be >= 0 (nats of log rho), got {self.gate_hysteresis}")
        if self.gate_release < 1:
            raise ValueError(f"--gate-release must be >= 1 (steps), got {self.gate_release}")
        if self.plot_episodes < 0:
            raise ValueError(f"--plot-episodes must be >= 0, got {self.plot_episodes}")


@dataclass(frozen=True)
class PerturbationConfig:
    """The authors' perturbation: a horizontal push with the gripper open, then a pause."""

    start_step: int = 0
    """Step at which the push begins."""
    push_steps: int = 35
    """Steps of pushing (the authors: 35)."""
    magnitude: float = 0.10
    """Total commanded push in metres (the authors: about 10 cm)."""
    theta_low: float = 0.0
    """Lower end of the push direction's angle in the table plane (radians)."""
    theta_high: float = 1.5707963267948966
    """Upper end (exclusive) of the angle (the authors: pi/2)."""
    pause_steps: int = 9
    """Steps of zero action after the push (the authors: 9)."""
    trigger: str = "step"
    """'step': the push begins at --perturbation.start-step (the authors'); 'grasp' (b2m's): it begins
    --perturbation.start-step steps after the object is first held, so that recovery is tested with the object
    in hand. An episode that never grasps is never pushed (the summary counts the pushed ones)."""
    gripper: str = "open"
    """'open': the gripper is open during the push and the pause (the authors'); 'hold' (b2m's): it keeps the state
    it had when the push began, so that a held object stays in hand."""

    def __post_init__(self) -> None:
        if self.start_step < 0 or self.push_steps < 1 or self.pause_steps < 0:
            raise ValueError("perturbation needs start_step >= 0, push_steps >= 1 and pause_steps >= 0")
        if self.trigger not in ("step", "grasp"):
            raise ValueError(f"--perturbation.trigger must be 'step' or 'grasp', got {self.trigger!r}")
        if self.gripper not in ("open", "hold"):
            raise ValueError(f"--perturbation.gripper must be 'open' or 'hold', got {self.gripper!r}")
        if not self.magnitude > 0:
            raise ValueError(f"perturbation magnitude must be > 0 metres, got {self.magnitude}")
        if not self.theta_low < self.theta_high:
            raise ValueError(f"need theta_low < theta_high, got {self.theta_low}, {self.theta_high}")


# b2m's push with the object in hand (docs/results.md, "A push with the object in hand"): the authors' push, begun
# 5 steps after the first grasp (the cylinder is then ~10 cm off the table), with the gripper kept closed.
CARRY_PUSH = {"trigger": "grasp", "gripper": "hold", "start_step": 5}
# The other quadrant of push directions, theta ~ U[pi/2, pi): away from the bin along x (the authors': U[0, pi/2)).
OTHER_QUADRANT = {"theta_low": 1.5707963267948966, "theta_high": 3.141592653589793}


@dataclass(frozen=True)
class EvalConfig:
    """Roll out a policy (BC, BC+recovery, or the scripted demonstrator) for seeded episodes under one condition."""

    task: str = "pick-and-drop"
    """Task name."""
    policy: Path | None = None
    """BC run folder; leave out and pass --expert to evaluate the scripted demonstrator."""
    encoder: Path | None = None
    """Encoder run folder (with --density: BC+recovery)."""
    density: Path | None = None
    """Density run folder (with --encoder: BC+recovery)."""
    expert: bool = False
    """Evaluate the scripted demonstrator (noise on) instead of a policy: the reference row."""
    condition: str = "nominal"
    """'nominal' or 'perturbed'."""
    episodes: int = 100
    """Number of seeded episodes."""
    seed: int = 0
    """Episode i uses env seed 1_000_000 + seed * 100003 + i (disjoint from the demonstrations' seeds)."""
    out: Path = Path("results/eval.json")
    """Summary JSON; per-episode records go to the same name with .jsonl."""
    workers: int = field(default_factory=lambda: __import__("os").cpu_count() or 1)
    """Worker processes (spawned). Results do not depend on it."""
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    """Perturbation protocol (used when --condition perturbed)."""
    recovery_mode: str = "log-unit"
    """'log-unit' (authors' code) or 'density' (paper's text)."""
    gate_mode: str = "log"
    """'log' (authors' code) or 'density' (paper's text)."""
    eta: float | None = None
    """Recovery step (m); default: calibrated median demonstration step."""
    eps: float | None = None
    """Gate offset; default: calibrated on held-out demonstrations."""
    tau: float | None = None
    """Gate temperature; default 0.5 for the log gate."""
    blend: str = "linear"
    """'linear': rho_bar * pi + (1 - rho_bar) * pi_R (the paper's); 'tangent': only the part of pi that descends the
    density is faded out, so that BC and recovery cannot cancel (see the README)."""
    gate_persist: int = 1
    """The gate reads the highest log rho of the episode's last this many steps, so that recovery acts only on dips
    that last (b2m's variant; 3 measured best with the linear blend, see the README). 1: this step's, as the paper."""
    gate_hysteresis: float = 0.0
    """Nats: once log rho falls below eps, recovery keeps the arm until log rho climbs above eps + this (b2m's
    variant, a Schmitt trigger; needs the log gate). 0: no memory, as the paper (1.5 measured no better, 3 lost the
    rescue: docs/results.md, "A hand-over with hysteresis")."""
    gate_release: int = 1
    """Steps: once recovery is in charge, BC gets the arm back only after log rho has been at or above eps this many
    steps in a row, so that one reading on the data does not interrupt a recovery (b2m's variant; with
    --gate-persist it debounces both edges of the hand-over; needs the log gate). 1: no memory, as the paper."""
    gripper_threshold: float | None = None
    """p(close) at which BC closes the gripper; default: calibrated when the policy was trained (0.5: the authors').
    Given alone, it is also the release threshold (one threshold, as in the authors' code)."""
    release_threshold: float | None = None
    """While the gripper is closed, BC opens it when p(close) falls below this; default: the one calibrated when the
    policy was trained, but the close threshold when --gripper-threshold is given or the run has no calibration."""
    solved_by: Path | None = None
    """An earlier eval JSON (e.g. nominal BC): also report rates over the seeds it solved."""
    record: int = 0
    """Keep frames and traces of the first this many episodes: `b2m eval` writes a GIF of each beside --out
    (<out>-ep<i>.gif, with rho_bar as a bar under each frame)."""
    max_episode_steps: int | None = None
    """Time limit override (default: the task's, 100 steps for pick-and-drop, 120 for push). For ablations:
    the reproduced tables always use the task's limit, perturbation steps included."""
    action_noise: float = 0.0
    """Actuation noise (b2m's condition, with either --condition): the std in metres of zero-mean Gaussian noise added
    to each axis of every xyz step the policy or the demonstrator sends (never to the push or the pause), so that the
    arm drifts off where it was told to go, step after step. The noise of step t depends only on (--seed, episode, t),
    so every policy meets the same draws. 0: none, as the paper."""

    def __post_init__(self) -> None:
        check_task(self.task)
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ValueError(f"--max-episode-steps must be >= 1, got {self.max_episode_steps}")
        _check_step_std("--action-noise", self.action_noise)
        if self.gripper_threshold is not None and not 0.0 < self.gripper_threshold < 1.0:
            raise ValueError(f"--gripper-threshold must be in (0, 1), got {self.gripper_threshold}")
        if self.release_threshold is not None and not 0.0 < self.release_threshold < 1.0:
            raise ValueError(f"--release-threshold must be in (0, 1), got {self.release_threshold}")
        if self.condition not in ("nominal", "perturbed"):
            raise ValueError(f"--condition must be 'nominal' or 'perturbed', got {self.condition!r}")
        if self.expert == (self.policy is not None):
            raise ValueError("pass exactly one of --policy RUN or --expert")
        if (self.encoder is None) != (self.density is None):
            raise ValueError("pass both --encoder and --density for BC+recovery, or neither for plain BC")
        if self.expert and self.encoder is not None:
            raise ValueError("--expert takes no --encoder/--density")
        if self.episodes < 1 or self.workers < 1:
            raise ValueError("--episodes and --workers must be >= 1")
        if self.recovery_mode not in ("log-unit", "density"):
            raise ValueError(f"--recovery-mode must be 'log-unit' or 'density', got {self.recovery_mode!r}")
        if self.gate_mode not in ("log", "density"):
            raise ValueError(f"--gate-mode must be 'log' or 'density', got {self.gate_mode!r}")
        if self.blend not in ("linear", "tangent"):
            raise ValueError(f"--blend must be 'linear' or 'tangent', got {self.blend!r}")
        if self.gate_persist < 1:
            raise ValueError(f"--gate-persist must be >= 1 (steps), got {self.gate_persist}")
        if not self.gate_hysteresis >= 0:
            raise ValueError(f"--gate-hysteresis must be >= 0 (nats of log rho), got {self.gate_hysteresis}")
        if self.gate_hysteresis > 0 and self.gate_mode != "log":
            raise ValueError("--gate-hysteresis is in nats of log rho: it needs --gate-mode log")
        if self.gate_release < 1:
            raise ValueError(f"--gate-release must be >= 1 (steps), got {self.gate_release}")
        if self.gate_release > 1 and self.gate_mode != "log":
            raise ValueError("--gate-release compares log rho with eps: it needs --gate-mode log")


@dataclass(frozen=True)
class CollectRolloutsConfig:
    """Collect a policy's own successful rollouts (e.g. BC+recovery after pushes) as demonstrations, for BC to learn from."""

    policy: Path
    """BC run folder."""
    encoder: Path | None = None
    """Encoder run folder (with --density: the rollouts are BC+recovery's, the point of this command)."""
    density: Path | None = None
    """Density run folder (with --encoder)."""
    task: str = "pick-and-drop"
    """Task name."""
    condition: str = "perturbed"
    """'perturbed' (the pushes recovery learns to undo) or 'nominal'."""
    episodes: int = 300
    """Rollouts to run; only the successful ones are kept unless --keep-failures."""
    seed: int = 100
    """Evaluation seed of the rollouts (see `b2m eval --seed`): keep it apart from the seeds you evaluate on."""
    demos: Path | None = None
    """A demonstration set to copy in first, with its train/valid masks; the rollouts all go to mask/train."""
    out: Path = Path("data/rollouts.hdf5")
    """Output HDF5 file."""
    overwrite: bool = False
    """Replace `out` if it exists."""
    keep_failures: bool = False
    """Keep the unsuccessful rollouts too."""
    max_kept: int | None = None
    """Keep at most this many rollouts (the first ones by episode index), to cap their share of the data."""
    valid_fraction: float = 0.1
    """Without --demos: fraction of the rollouts put in mask/valid."""
    workers: int = field(default_factory=lambda: __import__("os").cpu_count() or 1)
    """Worker processes (spawned). Results do not depend on it."""
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    """Perturbation protocol (used when --condition perturbed)."""
    blend: str = "linear"
    """BC+recovery blend, as in `b2m eval --blend`."""
    gate_persist: int = 1
    """Steps a log-rho dip must last before recovery acts, as in `b2m eval --gate-persist`."""

    def __post_init__(self) -> None:
        _check_fraction("--valid-fraction", self.valid_fraction)
        if self.max_kept is not None and self.max_kept < 1:
            raise ValueError(f"--max-kept must be >= 1 (or left out to keep every rollout), got {self.max_kept}")
        p = self.perturbation
        if self.condition == "perturbed" and (p.trigger != "step" or p.start_step != 0):
            # the kept steps (the policy's own) must be one unbroken run from the takeover to the end
            raise ValueError("collect rollouts keeps the steps after the push, so the push must open the episode: "
                             "--perturbation.trigger step and --perturbation.start-step 0")
        self.eval_config()  # the policy, condition and blend checks of `b2m eval`

    def eval_config(self) -> EvalConfig:
        return EvalConfig(task=self.task, policy=self.policy, encoder=self.encoder, density=self.density,
                          condition=self.condition, episodes=self.episodes, seed=self.seed, workers=self.workers,
                          perturbation=self.perturbation, blend=self.blend, gate_persist=self.gate_persist,
                          out=self.out.with_suffix(".json"))



# The presets of `b2m reproduce` (b2m.evaluate.reproduce.PRESETS holds their settings; a test keeps the two equal).
PRESET_NAMES = ("paper", "paper-resnet18", "paper-ensemble", "paper-dart", "paper-via", "paper-hidden64", "quick",
                "smoke")


@dataclass(frozen=True)
class ReproduceConfig:
    """From nothing to the paper's Tables I and II: collect, train, evaluate, plot (cached stages)."""

    out: Path = Path("results")
    """Results folder (data, runs, evals, plots, videos, results.md/json, run.log)."""
    preset: str = "paper"
    """'paper' (the paper's data sizes, 100 trials per cell), 'paper-resnet18' (the same with the paper's ResNet18
    BC, 1250 steps: about twice as long), 'paper-ensemble' (the same with the best 3 of 5 density seeds per task
    averaged by `b2m ensemble`, and the tangent blend: b2m's best measured recovery; 8 more density trainings),
    'paper-dart' (the same as 'paper', with every BC trained on demonstrations collected with 1 cm of injected noise,
    DART; the density on the clean ones; b2m's, beyond the paper's protocol),
    'paper-via' (the same as 'paper', with the pick-and-drop BCs trained on demonstrations that come in to the cylinder
    from a random side through a point 6 cm from it, `b2m collect demos --via-radius 0.06`; the density on the paper's
    demonstrations; b2m's, beyond the paper's protocol),
    'paper-hidden64' (the same as 'paper', with 64 units instead of the paper's 16 in the FC after the density's o_0
    trunk, `b2m train density --hidden 64`; b2m's),
    'quick' (a first look at every stage, plot and video on small data and budgets: 4.7 min on 2 AMD cores; too small
    to show the method's effect) or 'smoke' (tiny, for CI)."""
    seed: int = 0
    """Seed of data collection, training and evaluation."""
    force: bool = False
    """Rerun every stage even if its cached output matches its config."""
    workers: int = field(default_factory=lambda: __import__("os").cpu_count() or 1)
    """Evaluation worker processes."""
    gripper_quantile: float | None = None
    """BC's close-threshold quantile, as `b2m train policy --gripper-quantile` (default: that command's). Changing it
    in an existing results folder recalibrates its BC runs in seconds (`b2m calibrate policy`) instead of
    retraining them, then re-evaluates the cells that use them."""
    calibration_quantile: float | None = None
    """The gate's eps quantile of held-out log rho, as `b2m train density --calibration-quantile` (default: that
    command's; `b2m ensemble`'s for the ensemble preset). Changing it recalibrates the density runs in seconds
    (`b2m calibrate density`) instead of retraining them, then re-evaluates the BC+R cells."""

    def __post_init__(self) -> None:
        if self.gripper_quantile is not None:
            _check_fraction("--gripper-quantile", self.gripper_quantile)
        if self.calibration_quantile is not None and not 0 < self.calibration_quantile < 1:
            raise ValueError(f"--calibration-quantile must be in (0, 1), got {self.calibration_quantile}")
        if self.preset not in PRESET_NAMES:
            raise ValueError(f"--preset must be one of {', '.join(PRESET_NAMES)}; got {self.preset!r}")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")
