"""Scripted demonstrators that play the human teleoperator, one per task, plus exploration."""

from __future__ import annotations

from b2m.envs import check_task
from b2m.experts.base import Expert
from b2m.experts.explore import ExploreExpert
from b2m.experts.pick_and_drop import PickAndDropExpert
from b2m.experts.push import PushExpert
from b2m.experts.teleop import TeleopNoise, TeleopNoiseConfig

EXPERTS: dict[str, type[Expert]] = {"pick-and-drop": PickAndDropExpert, "push": PushExpert}


def make_expert(task: str, noise: TeleopNoiseConfig | None = None, seed: int = 0) -> Expert:
    """The demonstrator for ``task``; ``noise=TeleopNoiseConfig.off()`` for a clean one."""
    return EXPERTS[check_task(task)](noise=noise, seed=seed)


__all__ = ["EXPERTS", "Expert", "ExploreExpert", "TeleopNoise", "TeleopNoiseConfig", "make_expert"]
