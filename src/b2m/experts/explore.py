"""Task-agnostic exploration for the encoder's data D'.

The gripper wanders through the whole workspace in smooth random motions between random
waypoints, opens and closes at random, and every few waypoints goes down to the object so
that it touches and pushes it: the encoder must learn that the object's position does not
move the latent. A random close there seldom grasps it: in the default D' (6 x 800 steps) the
object is never lifted. ``carry_prob`` (b2m's, off by default) makes some waypoints
deliberate grasps (the pick-and-drop demonstrator's approach, descent, close and lift),
followed by 2-4 random waypoints with the gripper held closed, so that D' also shows the
object carried through the workspace. Without it the encoder misreads the frames over the
bin with the cylinder in hand by several cm (``benchmarks/gate_alarms.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import scene
from b2m.experts.base import Expert
from b2m.experts.pick_and_drop import PickAndDropExpert
from b2m.experts.teleop import TeleopNoiseConfig

# Scripted exploration is smooth: small OU noise, no hesitations or overshoots (each is a
# velocity jump that the arm's lag turns into equivariance error).
EXPLORE_NOISE = TeleopNoiseConfig(ou_sigma=0.003, ou_theta=0.2, hesitation_prob=0.0, overshoot_prob=0.0)
GRASP_STEPS = 60  # a deliberate grasp that has not lifted the object by then is given up


class ExploreExpert(Expert):
    gain = 0.35

    def __init__(self, noise: TeleopNoiseConfig | None = None, seed: int = 0, object_prob: float = 0.3,
                 carry_prob: float = 0.0):
        super().__init__(noise or EXPLORE_NOISE, seed)
        self.object_prob, self.carry_prob = object_prob, carry_prob
        # A deliberate grasp is the demonstrator's own approach, descent, close and lift (clean commands;
        # this explorer's noise is added around them as around every step).
        self._picker = PickAndDropExpert(seed=seed)

    def _reset(self, info: dict[str, Any]) -> None:
        self.grip = 0.0
        self.grasping = 0  # steps left for a deliberate grasp (0: none under way)
        self.carry = 0  # waypoints left to carry the object with the gripper held closed
        self._new_waypoint(info)

    def _new_waypoint(self, info: dict[str, Any]) -> None:
        r = self.rng
        self.budget = 0
        if self.carry > 0:  # carrying: random waypoints, the gripper stays closed
            self.carry -= 1
            self.goal = r.uniform(scene.WORKSPACE_LOW, scene.WORKSPACE_HIGH)
            self.budget = int(r.integers(12, 30))
            if self.carry == 0:
                self.grip = 0.0  # let go on the way to the last one
            return
        # Drawn only when carry_prob > 0, so that the default's random stream (and its D') is unchanged.
        o = info["object_pos"][:2]
        reachable = np.all(o > scene.WORKSPACE_LOW[:2] + 0.01) and np.all(o < scene.WORKSPACE_HIGH[:2] - 0.01)
        if self.carry_prob > 0 and r.random() < self.carry_prob and reachable:
            self._picker.reset(info)
            self.grasping, self.grip = GRASP_STEPS, 0.0
            return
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
        if self.grasping:
            self.grasping -= 1
            xyz, self.grip = self._picker._clean(info)
            # never command past the workspace's walls: a step the arm cannot take breaks E(s') = E(s) + a
            xyz = np.clip(ee + xyz, scene.WORKSPACE_LOW, scene.WORKSPACE_HIGH) - ee
            if self._picker.phase == "carry":  # lifted with the object in hand: carry it at random instead
                self.grasping, self.grip = 0, 1.0
                self.carry = int(self.rng.integers(2, 5))
                self._new_waypoint(info)
            elif self.grasping == 0:  # no grasp in time (it keeps missing): give up, open
                self.grip = 0.0
                self._new_waypoint(info)
            else:
                return xyz, self.grip
        self.budget -= 1
        if self.budget <= 0 or np.linalg.norm(self.goal - ee) < 0.015:
            self._new_waypoint(info)
            if self.grasping:
                return self._clean(info)
        return self.towards(ee, self.goal), self.grip
