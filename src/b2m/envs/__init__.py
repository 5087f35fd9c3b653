"""Task registry: ``make_env(name)`` builds any task by its name.

Also registers the Gymnasium ids ``b2m/PickAndDrop-v0`` and ``b2m/Push-v0``.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

from typing import Any

import gymnasium as gym

from b2m.envs.pick_and_drop import PickAndDropEnv
from b2m.envs.push import PushEnv
from b2m.envs.tabletop import ALLOWED_IMAGE_SIZES, MAX_STEP, TabletopEnv

TASKS: dict[str, type[TabletopEnv]] = {
    "pick-and-drop": PickAndDropEnv,
    "push": PushEnv,
}

GYM_IDS = {"pick-and-drop": "b2m/PickAndDrop-v0", "push": "b2m/Push-v0"}


def check_task(name: str) -> str:
    """Return ``name`` if it is a registered task, else raise a ValueError listing them."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; the tasks are: {', '.join(sorted(TASKS))}")
    return name


def make_env(name: str, **kwargs: Any) -> TabletopEnv:
    """Build the task ``name`` with env kwargs (``image_size``, ``lag_tau``, ...)."""
    return TASKS[check_task(name)](**kwargs)


for _name, _id in GYM_IDS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point=TASKS[_name], max_episode_steps=None)

__all__ = ["TASKS", "GYM_IDS", "ALLOWED_IMAGE_SIZES", "MAX_STEP", "make_env", "check_task", "TabletopEnv"]
