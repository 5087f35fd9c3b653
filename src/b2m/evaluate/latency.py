"""Wall-clock latency of a policy's ``act()``, batch 1, as a deployed controller calls it."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def act_latency(agent: Any, obs: dict[str, np.ndarray], n: int = 300, warmup: int = 20) -> dict[str, float]:
    """Median and 99th percentile of ``agent.act(obs)`` in milliseconds, after ``reset(obs)`` and a warm-up.

    The warm-up keeps one-off costs (allocator growth, lazy kernel selection) out of the figures.
    """
    agent.reset(obs)
    for _ in range(warmup):
        agent.act(obs)
    ms = np.empty(n)
    for k in range(n):
        t = time.perf_counter()
        agent.act(obs)
        ms[k] = (time.perf_counter() - t) * 1000
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99))}
