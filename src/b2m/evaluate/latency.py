"""Wall-clock latency of a policy's ``act()``, batch 1, as a deployed controller calls it."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def act_latency(agents: dict[str, Any], obs: dict[str, np.ndarray], n: int = 300, warmup: int = 20) -> dict[str, dict[str, float]]:
    """Median and 99th percentile of each agent's ``act(obs)`` in milliseconds, after ``reset(obs)`` and a warm-up.

    The agents take turns call by call, so a slow patch of a shared machine slows them all
    alike and their ratio stays fair. The warm-up keeps one-off costs (allocator growth,
    lazy kernel selection) out of the figures.
    """
    for agent in agents.values():
        agent.reset(obs)
        for _ in range(warmup):
            agent.act(obs)
    ms = {name: np.empty(n) for name in agents}
    for k in range(n):
        for name, agent in agents.items():
            t = time.perf_counter()
            agent.act(obs)
            ms[name][k] = (time.perf_counter() - t) * 1000
    return {name: {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99))} for name, v in ms.items()}
