"""Demonstrator for ``pick-and-drop``: approach, descend, close, lift, carry, release.

With ``via_radius`` > 0 (b2m's option, not the paper's) it first passes over a point that far from
the cylinder, at a bearing drawn uniformly around it, and comes in from there: its demonstrations
reach each cylinder from every side instead of only along the way in from home.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import scene
from b2m.experts.base import Expert
from b2m.experts.teleop import TeleopNoiseConfig

APPROACH_Z = 0.07
GRASP_Z = 0.012
CARRY_Z = 0.13


VIA_REACHED = 0.015  # m; close enough to the via point to turn in, so the arm does not stop there
VIA_MARGIN = 0.01  # m kept inside the workspace when a via point would fall outside it


class PickAndDropExpert(Expert):
    min_speed = 0.008

    def __init__(self, noise: TeleopNoiseConfig | None = None, seed: int = 0, via_radius: float = 0.0) -> None:
        super().__init__(noise, seed)
        self.via_radius = via_radius
        # a stream of its own, so that the teleop noise of episode `seed` is the same with and without via points
        self._via_rng = np.random.default_rng([seed, 29])

    def _reset(self, info: dict[str, Any]) -> None:
        self.phase = "approach"
        self.timer = 0
        self.via = None
        if self.via_radius > 0:
            bearing = self._via_rng.uniform(0.0, 2 * np.pi)
            xy = info["object_pos"][:2] + self.via_radius * np.array([np.cos(bearing), np.sin(bearing)])
            xy = np.clip(xy, scene.WORKSPACE_LOW[:2] + VIA_MARGIN, scene.WORKSPACE_HIGH[:2] - VIA_MARGIN)
            self.via, self.phase = np.array([xy[0], xy[1], APPROACH_Z]), "via"

    def _clean(self, info: dict[str, Any]) -> tuple[np.ndarray, float]:
        ee, obj = info["ee_pos"], info["object_pos"]
        zero = np.zeros(3)
        if self.phase == "via":
            if np.linalg.norm((self.via - ee)[:2]) < VIA_REACHED:
                self.phase = "approach"
            else:
                return self.towards(ee, self.via), 0.0
        if self.phase == "approach":
            goal = np.array([obj[0], obj[1], APPROACH_Z])
            if np.linalg.norm((goal - ee)[:2]) < 0.008:
                self.phase = "descend"
            return self.towards(ee, goal), 0.0
        if self.phase == "descend":
            goal = np.array([obj[0], obj[1], GRASP_Z])
            if ee[2] < GRASP_Z + 0.006 and np.linalg.norm((goal - ee)[:2]) < 0.008:
                self.phase, self.timer = "close", 0
            return self.towards(ee, goal), 0.0
        if self.phase == "close":
            self.timer += 1
            if self.timer >= 2:
                self.phase = "lift" if info["grasped"] else "regrasp"
            return zero, 1.0
        if self.phase == "regrasp":  # missed: open and try again from above
            self.phase = "approach"
            return zero, 0.0
        if self.phase == "lift":
            if not info["grasped"]:
                self.phase = "approach"
                return zero, 0.0
            goal = np.array([ee[0], ee[1], CARRY_Z])
            if ee[2] > CARRY_Z - 0.02:
                self.phase = "carry"
            return self.towards(ee, goal), 1.0
        if self.phase == "carry":
            goal = np.array([scene.BIN_POS[0], scene.BIN_POS[1], CARRY_Z])
            if np.linalg.norm((goal - ee)[:2]) < 0.012:
                self.phase, self.timer = "release", 0
            return self.towards(ee, goal), 1.0
        # release: open over the bin and hold still
        return zero, 0.0
