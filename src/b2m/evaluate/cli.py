"""``b2m eval``."""

from __future__ import annotations

import json

from b2m.config import EvalConfig
from b2m.evaluate.rollout import evaluate


def run(cfg: EvalConfig) -> dict:
    summary, records = evaluate(cfg)
    brief = {k: v for k, v in summary.items() if k not in ("config", "solved_seeds_list")}
    print(json.dumps(brief, indent=2))
    print(f"wrote {cfg.out} and {cfg.out.with_suffix('.jsonl')}")
    for path in write_videos(cfg, records):
        print(f"wrote {path}")
    return summary


def write_videos(cfg: EvalConfig, records: list[dict]) -> list:
    """A GIF per recorded episode (``--record N``: the first N), beside the JSON: ``<out>-ep<i>.gif``."""
    from b2m.viz.plots import episode_video

    label = "expert" if cfg.expert else ("BC" if cfg.density is None else "BC+R")
    return [episode_video(r, cfg.out.with_name(f"{cfg.out.stem}-ep{r['episode']}.gif"), f"{label}  ep={r['episode']}")
            for r in records if "frames" in r]
