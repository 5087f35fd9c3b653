"""Scripted demonstrators that play the human teleoperator, one per task, plus exploration."""

from __future__ import annotations

from b2m.envs import check_task
from b2m.experts.base import Expert
from b2m.experts.explore import ExploreExpert
from b2m.experts.pick_and_drop import PickAndDropExpert
from b2m.experts.push import PushExpert
from b2m.experts.teleop import TeleopNoise, TeleopNoiseConfig

EXPERTS: dict[str, type[Expert]] = {"pick-and-drop": PickAndDropExpert, "push": PushExpert}


def make_expert(task: str, noise: TeleopNoiseConfig | None = None, seed: int = 0, via_radius: float = 0.0) -> Expert:
    """The demonstrator for ``task``; ``noise=TeleopNoiseConfig.off()`` for a clean one.

    ``via_radius`` > 0 (pick-and-drop only): come in to the object from a random side, through a point
    that far from it (see :class:`PickAndDropExpert`).
    """
    if via_radius:
        if check_task(task) != "pick-and-drop":
            raise ValueError(f"via_radius is a pick-and-drop option; task {task!r} has no approach to vary")
        return PickAndDropExpert(noise=noise, seed=seed, via_radius=via_radius)
    return EXPERTS[check_task(task)](noise=noise, seed=seed)


__all__ = ["EXPERTS", "Expert", "ExploreExpert", "TeleopNoise", "TeleopNoiseConfig", "make_expert"]
