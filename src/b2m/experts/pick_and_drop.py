"""Demonstrator for ``pick-and-drop``: approach, descend, close, lift, carry, release."""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import scene
from b2m.experts.base import Expert

APPROACH_Z = 0.07
GRASP_Z = 0.012
CARRY_Z = 0.13


class PickAndDropExpert(Expert):
    min_speed = 0.008
    def _reset(self, info: dict[str, Any]) -> None:
        self.phase = "approach"
        self.timer = 0

    def _clean(self, info: dict[str, Any]) -> tuple[np.ndarray, float]:
        ee, obj = info["ee_pos"], info["object_pos"]
        zero = np.zeros(3)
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
