"""``b2m eval``."""

from __future__ import annotations

import json

from b2m.config import EvalConfig
from b2m.evaluate.rollout import evaluate


def run(cfg: EvalConfig) -> dict:
    summary, _ = evaluate(cfg)
    brief = {k: v for k, v in summary.items() if k not in ("config", "solved_seeds_list")}
    print(json.dumps(brief, indent=2))
    print(f"wrote {cfg.out} and {cfg.out.with_suffix('.jsonl')}")
    return summary
