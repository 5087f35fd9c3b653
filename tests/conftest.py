import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import pytest

from b2m.config import CollectDemosConfig, CollectExploreConfig
from b2m.data.collect import collect_demos, collect_explore


@pytest.fixture(scope="session")
def tiny_demos(tmp_path_factory) -> Path:
    """A small pick-and-drop dataset shared by the tests (read-only)."""
    out = tmp_path_factory.mktemp("data") / "pick.hdf5"
    collect_demos(CollectDemosConfig(task="pick-and-drop", episodes=6, seed=0, out=out))
    return out


@pytest.fixture(scope="session")
def tiny_push(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "push.hdf5"
    collect_demos(CollectDemosConfig(task="push", episodes=4, seed=0, out=out))
    return out


@pytest.fixture(scope="session")
def tiny_explore(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "explore.hdf5"
    collect_explore(CollectExploreConfig(episodes=3, steps_per_episode=120, seed=0, out=out))
    return out


@pytest.fixture
def interrupt_bc(monkeypatch):
    """``interrupt_bc(k)``: Ctrl-C (KeyboardInterrupt) at the k-th batch of `b2m train policy`; ``interrupt_bc(None)``
    lets it run again."""
    import b2m.train.policy as tp

    real = tp.random_shift

    def arm(k: int | None) -> None:
        calls = {"n": 0}

        def cut(*a, **kw):
            calls["n"] += 1
            if calls["n"] == k:
                raise KeyboardInterrupt
            return real(*a, **kw)

        monkeypatch.setattr(tp, "random_shift", real if k is None else cut)

    return arm
