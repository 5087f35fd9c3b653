"""``pick-and-drop``: pick up the cylinder and drop it into the bin."""

from __future__ import annotations

from typing import Any

import numpy as np

from b2m.envs import scene
from b2m.envs.tabletop import TabletopEnv

class PickAndDropEnv(TabletopEnv):
    """Pick the small orange cylinder and drop it into the fixed yellow bin.

    **Action space** ``Box(low=[-0.025]*3 + [0], high=[0.025]*3 + [1], shape=(4,), float32)``:
    ``[dx, dy, dz]`` is the commanded tip displacement for this 0.1 s step in metres
    (at most 2.5 cm per axis per step; larger commands are clipped); ``gripper >= 0.5``
    closes the gripper. The tip follows commands through a first-order velocity lag
    (``lag_tau``, 0.05 s by default) and stays inside the workspace box
    x in [-0.24, 0.24], y in [-0.15, 0.15], z in [0.008, 0.18] m.

    **Observation space** ``Dict(image=Box(0, 255, (H, W, 3), uint8), gripper=Box(0, 1, (1,), float32))``:
    the static front camera's RGB image (64x64 by default; 96 and 128 also work) and the
    gripper state (0 open, 1 closed). No ground-truth position is observed.

    **Reward** 1.0 on steps where ``drop_success`` holds, else 0.0.

    **Start state** The tip at the home pose (0, -0.02, 0.12), gripper open, at rest. The
    cylinder (radius 2 cm, height 4.4 cm) stands upright at a uniformly random spot with
    x in [-0.19, -0.04], y in [-0.12, 0.12]: the half of the table away from the bin,
    which is fixed at (0.17, 0.02).

    **Episode end** Terminates once the cylinder rests inside the bin (``drop_success``
    and its speed below 2 cm/s); truncates after 100 steps (``max_episode_steps``).

    **info** ``ee_pos``, ``object_pos``, ``target_pos`` (the bin's floor centre), each a
    float 3-vector in metres; ``grasped``; ``grasp_success`` (the cylinder was lifted at
    least 2 cm while the gripper was closed, at some point); ``drop_success`` (the cylinder rests inside the
    bin, not held); ``success`` (= ``drop_success``).

    Grasping: when the fingers close with the cylinder between them, a weld constraint
    holds it until the gripper opens (a stand-in for a firm frictional grip).
    """

    task_name = "pick-and-drop"
    default_max_steps = 100

    @property
    def target_pos(self) -> np.ndarray:
        return scene.BIN_POS

    def _task_info(self) -> dict[str, Any]:
        o = self.object_pos
        in_bin = (
            np.hypot(o[0] - scene.BIN_POS[0], o[1] - scene.BIN_POS[1]) < scene.BIN_INNER_RADIUS
            and o[2] < scene.BIN_HEIGHT
        )
        drop = bool(in_bin and not self._grasped)
        return {
            "grasp_success": bool(self._ever_lifted),
            "drop_success": drop,
            "success": drop,
        }
