"""Task-agnostic exploration for the encoder's data D'.

The gripper wanders through the whole workspace in smooth random motions between random
waypoints, opens and closes at random, and every few waypoints goes down to the object so
that it touches, pushes or picks it up and moves it: the encoder must learn that the object's
position does not move the latent.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import scene
from b2m.experts.base import Expert
from b2m.experts.teleop import TeleopNoiseConfig

# Scripted exploration is smooth: small OU noise, no hesitations or overshoots (each is a
# velocity jump that the arm's lag turns into equivariance error).
EXPLORE_NOISE = TeleopNoiseConfig(ou_sigma=0.003, ou_theta=0.2, hesitation_prob=0.0, overshoot_prob=0.0)


class ExploreExpert(Expert):
    gain = 0.35

    def __init__(self, noise: TeleopNoiseConfig | None = None, seed: int = 0, object_prob: float = 0.3):
        super().__init__(noise or EXPLORE_NOISE, seed)
        self.object_prob = object_prob

    def _reset(self, info: dict[str, Any]) -> None:
        self.grip = 0.0
        self._new_waypoint(info)

    def _new_waypoint(self, info: dict[str, Any]) -> None:
        r = self.rng
        if r.random() < self.object_prob:
            o = info["object_pos"]
            self.goal = np.array([o[0], o[1], r.uniform(0.01, 0.05)]) + np.r_[r.normal(0, 0.01, 2), 0]
        else:
            self.goal = r.uniform(scene.WORKSPACE_LOW, scene.WORKSPACE_HIGH)
        self.goal = np.clip(self.goal, scene.WORKSPACE_LOW, scene.WORKSPACE_HIGH)
        self.budget = int(r.integers(12, 30))
        if r.random() < 0.4:
            self.grip = 1.0 - self.grip

    def _clean(self, info: dict[str, Any]) -> tuple[np.ndarray, float]:
        ee = info["ee_pos"]
        self.budget -= 1
        if self.budget <= 0 or np.linalg.norm(self.goal - ee) < 0.015:
            self._new_waypoint(info)
        return self.towards(ee, self.goal), self.grip
