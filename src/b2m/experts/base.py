"""Scripted demonstrators: clean phase controllers on the true state, plus teleop noise."""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import MAX_STEP
from b2m.experts.teleop import TeleopNoise, TeleopNoiseConfig


class Expert:
    """A demonstrator: ``reset(info)`` at episode start, then ``act(info)`` every step.

    It reads the ground truth from the env's ``info`` (a human sees the scene), computes a
    clean command, and passes the xyz part through :class:`TeleopNoise`. The returned
    action, noise included, is what the env receives and what the dataset records.
    """

    gain: float = 0.5  # P-gain on the position error; below 1 because the arm lags

    def __init__(self, noise: TeleopNoiseConfig | None = None, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.noise = TeleopNoise(noise or TeleopNoiseConfig(), self.rng)

    def reset(self, info: dict[str, Any]) -> None:
        self.noise.reset()
        self._reset(info)

    def act(self, info: dict[str, Any]) -> np.ndarray:
        xyz, grip = self._clean(info)
        xyz = self.noise(xyz)
        return np.array([*xyz, grip], np.float32)

    min_speed: float = 0.0  # m per step; a decisive operator does not creep up on a goal

    def towards(self, ee: np.ndarray, goal: np.ndarray, gain: float | None = None) -> np.ndarray:
        err = np.asarray(goal) - ee
        step = (gain or self.gain) * err
        n, e = np.linalg.norm(step), np.linalg.norm(err)
        if 0 < n < self.min_speed:
            step *= min(self.min_speed, e) / n  # never past the goal
        return np.clip(step, -MAX_STEP, MAX_STEP)

    # hooks
    def _reset(self, info: dict[str, Any]) -> None:
        raise NotImplementedError

    def _clean(self, info: dict[str, Any]) -> tuple[np.ndarray, float]:
        raise NotImplementedError
