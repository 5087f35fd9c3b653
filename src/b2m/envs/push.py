"""``push``: with the gripper closed, push the cylinder into the green target area."""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import scene
from b2m.envs.tabletop import TabletopEnv


class PushEnv(TabletopEnv):
    """Push the orange cylinder with the closed gripper's tip into the green target area.

    Same scene, camera and dynamics as ``pick-and-drop``, so one encoder serves both.

    **Action space** ``Box(low=[-0.025]*3 + [0], high=[0.025]*3 + [1], shape=(4,), float32)``:
    ``[dx, dy, dz]`` is the commanded tip displacement per 0.1 s step in metres (at most
    2.5 cm per axis); the gripper entry is ignored because the gripper is closed throughout.
    Velocity lag and workspace bounds as in ``pick-and-drop``.

    **Observation space** ``Dict(image=Box(0, 255, (H, W, 3), uint8), gripper=Box(0, 1, (1,), float32))``;
    ``gripper`` is always 1 (closed).

    **Reward** 1.0 on steps where ``success`` holds, else 0.0.

    **Start state** Tip at the home pose (0, -0.02, 0.12), gripper closed. The cylinder at a
    uniformly random spot with x in [-0.19, -0.04], y in [-0.12, 0.12].

    **Episode end** ``success`` means the cylinder's centre is within 4 cm (the target's
    radius) of the target centre (0.04, 0.0) in the table plane. Terminates once successful
    and the cylinder has settled (speed below 2 cm/s); truncates after 120 steps.

    **info** ``ee_pos``, ``object_pos``, ``target_pos`` (the target centre), each a float
    3-vector in metres; ``grasped`` (always False); ``success``; ``object_to_target`` (m).
    """

    task_name = "push"
    default_max_steps = 120
    gripper_forced_closed = True

    @property
    def target_pos(self) -> np.ndarray:
        return scene.PUSH_TARGET_POS

    def _task_info(self) -> dict[str, Any]:
        o = self.object_pos
        dist = float(np.hypot(*(o[:2] - scene.PUSH_TARGET_POS[:2])))
        return {"success": dist < scene.PUSH_TARGET_RADIUS, "object_to_target": dist}
