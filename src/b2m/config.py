"""One frozen dataclass per command, parsed by tyro. Values are checked in ``__post_init__``."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import tyro

from b2m.envs import ALLOWED_IMAGE_SIZES, TASKS, check_task
from b2m.experts.teleop import TeleopNoiseConfig


def _check_env_fields(image_size: int, lag_tau: float) -> None:
    if image_size not in ALLOWED_IMAGE_SIZES:
        raise ValueError(f"--image-size must be one of {ALLOWED_IMAGE_SIZES}, got {image_size}")
    if lag_tau < 0:
        raise ValueError(f"--lag-tau must be >= 0, got {lag_tau}")


def _check_fraction(name: str, v: float) -> None:
    if not 0 <= v < 1:
        raise ValueError(f"{name} must be in [0, 1), got {v}")


def to_json_dict(cfg: Any) -> dict[str, Any]:
    """A JSON-ready dict of a config dataclass (paths as strings)."""

    def conv(v: Any) -> Any:
        if isinstance(v, Path):
            return str(v)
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
    lag_tau: float = 0.15
    """Velocity-lag time constant of the arm in seconds (0 disables)."""
    valid_fraction: float = 0.2
    """Fraction of episodes put in mask/valid."""
    noise: TeleopNoiseConfig = field(default_factory=TeleopNoiseConfig)
    """Teleoperation imperfections of the demonstrator."""

    def __post_init__(self) -> None:
        check_task(self.task)
        if self.episodes is None:
            object.__setattr__(self, "episodes", {"pick-and-drop": 120, "push": 60}[self.task])
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        _check_env_fields(self.image_size, self.lag_tau)
        _check_fraction("--valid-fraction", self.valid_fraction)

    def env_kwargs(self) -> dict[str, Any]:
        return {"image_size": self.image_size, "lag_tau": self.lag_tau}


@dataclass(frozen=True)
class CollectExploreConfig:
    """Collect task-agnostic exploration data D' for the encoder."""

    episodes: int = 6
    """Exploration episodes (the paper: 6 trajectories)."""
    steps_per_episode: int = 300
    """Steps per episode: 6 x 300 = 1800 steps, at least the paper's 1741."""
    seed: int = 0
    """Seed of the run."""
    out: Path = Path("data/explore.hdf5")
    """Output HDF5 file."""
    overwrite: bool = False
    """Replace `out` if it exists."""
    image_size: int = 64
    """Camera image side in pixels (64, 96 or 128)."""
    lag_tau: float = 0.15
    """Velocity-lag time constant of the arm in seconds (0 disables)."""
    object_prob: float = 0.3
    """Probability that a waypoint goes down to the object, to touch and move it."""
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
