"""Teleoperation-like imperfections layered on a clean controller's commands.

The paper's demonstrations came from a person in VR: velocity noise from a shaky hand,
a dead zone on the controller, and the odd pause or overshoot. ``TeleopNoise`` turns a
clean command into such a command; what it returns is what gets recorded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from b2m.envs import MAX_STEP


@dataclass(frozen=True)
class TeleopNoiseConfig:
    """Imperfections of the simulated teleoperator (all seeded)."""

    ou_sigma: float = 0.004
    """Stationary std (m per step) of the Ornstein-Uhlenbeck velocity noise; 0 disables it."""
    ou_theta: float = 0.25
    """Mean-reversion rate of the OU noise per step (smaller is smoother)."""
    dead_zone: float = 0.0025
    """Command components smaller than this (m per step) are sent as 0, as with a VR dead zone."""
    hesitation_prob: float = 0.02
    """Per-step probability of starting a hesitation (zero motion for a few steps)."""
    overshoot_prob: float = 0.02
    """Per-step probability of starting an overshoot (the command scaled up for a few steps)."""
    overshoot_gain: float = 1.6
    """Scale applied to the command during an overshoot."""
    burst_steps: tuple[int, int] = (2, 5)
    """Inclusive range of the length (steps) of a hesitation or overshoot."""

    def __post_init__(self) -> None:
        for name in ("ou_sigma", "dead_zone", "hesitation_prob", "overshoot_prob"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 < self.ou_theta <= 1:
            raise ValueError(f"ou_theta must be in (0, 1], got {self.ou_theta}")
        lo, hi = self.burst_steps
        if not 1 <= lo <= hi:
            raise ValueError(f"burst_steps must be (lo, hi) with 1 <= lo <= hi, got {self.burst_steps}")

    @classmethod
    def off(cls) -> "TeleopNoiseConfig":
        return cls(ou_sigma=0.0, dead_zone=0.0, hesitation_prob=0.0, overshoot_prob=0.0)


class TeleopNoise:
    """Stateful noise process; call :meth:`reset` at the start of every episode."""

    def __init__(self, cfg: TeleopNoiseConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.reset()

    def reset(self) -> None:
        self._ou = np.zeros(3)
        self._burst_left = 0
        self._burst_kind = ""

    def __call__(self, cmd: np.ndarray) -> np.ndarray:
        c = self.cfg
        out = np.asarray(cmd, float).copy()
        if c.ou_sigma > 0:
            # Discrete OU with stationary std ou_sigma.
            step_std = c.ou_sigma * np.sqrt(1 - (1 - c.ou_theta) ** 2)
            self._ou = (1 - c.ou_theta) * self._ou + step_std * self.rng.standard_normal(3)
            out += self._ou
        if self._burst_left == 0:
            u = self.rng.random()
            if u < c.hesitation_prob:
                self._burst_kind = "hesitate"
            elif u < c.hesitation_prob + c.overshoot_prob:
                self._burst_kind = "overshoot"
            else:
                self._burst_kind = ""
            if self._burst_kind:
                self._burst_left = int(self.rng.integers(c.burst_steps[0], c.burst_steps[1] + 1))
        if self._burst_left > 0:
            self._burst_left -= 1
            out = out * (0.0 if self._burst_kind == "hesitate" else c.overshoot_gain)
        out[np.abs(out) < c.dead_zone] = 0.0
        return np.clip(out, -MAX_STEP, MAX_STEP)
