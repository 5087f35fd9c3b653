"""``b2m inspect``: a dataset's summary, contact sheet and one animated episode."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from b2m.data.dataset import open_dataset
from b2m.viz.media import grid, write_gif, write_image


def summarize(path: Path) -> dict[str, Any]:
    with open_dataset(path) as ds:
        attrs = [ds.attrs(n) for n in ds.episodes]
        lengths = np.array([ds.lengths[n] for n in ds.episodes])
        s: dict[str, Any] = {
            "path": str(path),
            "task": ds.task,
            "env_kwargs": ds.env_kwargs,
            "episodes": len(ds.episodes),
            "steps": int(lengths.sum()),
            "mean_length": float(lengths.mean()),
            "image_size": list(ds.image_shape),
            "train_episodes": len(ds.train),
            "valid_episodes": len(ds.valid),
        }
        for key in ("success", "grasp_success", "drop_success"):
            vals = [a[key] for a in attrs if key in a]
            if vals:
                s[f"{key}_rate"] = float(np.mean(vals))
    return s


def inspect_dataset(path: Path, episode: int = 0, sheet_episodes: int = 8, sheet_frames: int = 8) -> dict[str, Any]:
    """Print-ready summary; writes ``<stem>_sheet.png`` and ``<stem>_episode.gif`` beside ``path``."""
    path = Path(path)
    summary = summarize(path)
    with open_dataset(path) as ds:
        if not 0 <= episode < len(ds.episodes):
            raise ValueError(f"--episode must be in [0, {len(ds.episodes) - 1}], got {episode}")
        # Contact sheet: one row per episode, frames evenly spaced in time.
        rows = []
        for name in ds.episodes[:sheet_episodes]:
            img = ds.episode(name).image
            idx = np.linspace(0, len(img) - 1, sheet_frames).round().astype(int)
            rows.append(img[idx])
        sheet = grid(np.concatenate(rows), cols=sheet_frames)
        sheet_path = write_image(path.with_name(path.stem + "_sheet.png"), sheet)
        gif_path = write_gif(path.with_name(path.stem + "_episode.gif"), ds.episode(ds.episodes[episode]).image)
    summary["contact_sheet"] = str(sheet_path)
    summary["gif"] = str(gif_path)
    return summary
