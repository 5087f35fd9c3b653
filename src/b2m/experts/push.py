"""Demonstrator for ``push``: get behind the cylinder, lower the tip, push it to the target."""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import scene
from b2m.experts.base import Expert

TRAVEL_Z = 0.09
PUSH_Z = 0.012
BEHIND = scene.OBJECT_RADIUS + 0.016  # tip centre to object centre when in contact


class PushExpert(Expert):
    def _reset(self, info: dict[str, Any]) -> None:
        self.phase = "above"

    def _clean(self, info: dict[str, Any]) -> tuple[np.ndarray, float]:
        ee, obj, tgt = info["ee_pos"], info["object_pos"], info["target_pos"]
        to_t = tgt[:2] - obj[:2]
        dist = np.linalg.norm(to_t)
        if dist < 0.012:
            self.phase = "done"
        elif self.phase == "done" and dist > 0.025:
            self.phase = "rise"
        if self.phase == "done":  # lift clear of the object and wait
            return self.towards(ee, np.array([ee[0], ee[1], TRAVEL_Z])), 1.0
        u = to_t / dist
        behind = obj[:2] - u * (BEHIND + 0.02)
        rel = ee[:2] - obj[:2]
        along = rel @ u  # negative: tip is behind the object
        lateral = rel - along * u
        if self.phase == "rise":  # clear the object's top before travelling
            if ee[2] > TRAVEL_Z - 0.015:
                self.phase = "above"
            return self.towards(ee, np.array([ee[0], ee[1], TRAVEL_Z])), 1.0
        if self.phase == "above":
            goal = np.array([behind[0], behind[1], TRAVEL_Z])
            if np.linalg.norm(ee[:2] - behind) < 0.01:
                self.phase = "lower"
            return self.towards(ee, goal), 1.0
        if self.phase == "lower":
            goal = np.array([behind[0], behind[1], PUSH_Z])
            if ee[2] < PUSH_Z + 0.008:
                self.phase = "push"
            return self.towards(ee, goal), 1.0
        # push: drive through the object's centre, correcting the lateral offset
        if np.linalg.norm(lateral) > 0.013 or along > -0.01:
            self.phase = "retreat"
        if self.phase == "retreat":
            self.phase = "rise"
            return np.array([0.0, 0.0, 0.02]), 1.0
        step = u * min(0.015, 0.4 * dist + 0.004) - 0.8 * lateral
        goal_z = PUSH_Z - ee[2]
        return np.clip(np.array([step[0], step[1], 0.5 * goal_z]), -0.025, 0.025), 1.0
