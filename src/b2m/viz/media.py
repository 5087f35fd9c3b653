"""Image grids, GIFs and videos, written atomically."""

from __future__ import annotations

import os
from pathlib import Path

import imageio.v3 as iio
import numpy as np


def atomic_path(path: Path) -> Path:
    """A temporary sibling of ``path`` (same suffix, so writers pick the right format)."""
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


def write_image(path: Path, image: np.ndarray) -> Path:
    path = Path(path)
    tmp = atomic_path(path)
    iio.imwrite(tmp, image)
    os.replace(tmp, path)
    return path


def write_gif(path: Path, frames: np.ndarray | list[np.ndarray], fps: int = 10, upscale: int = 2) -> Path:
    """Write frames (T, H, W, 3) uint8 as a looping GIF, upscaled by pixel repetition."""
    path = Path(path)
    f = np.asarray(frames)
    if upscale > 1:
        f = f.repeat(upscale, axis=1).repeat(upscale, axis=2)
    tmp = atomic_path(path)
    iio.imwrite(tmp, f, duration=1000 / fps, loop=0)
    os.replace(tmp, path)
    return path


def grid(images: np.ndarray, cols: int, pad: int = 2, fill: int = 255) -> np.ndarray:
    """Tile (N, H, W, 3) images into one image with ``cols`` columns."""
    n, h, w, c = images.shape
    rows = -(-n // cols)
    out = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, c), fill, np.uint8)
    for i, im in enumerate(images):
        r, k = divmod(i, cols)
        out[pad + r * (h + pad) : pad + r * (h + pad) + h, pad + k * (w + pad) : pad + k * (w + pad) + w] = im
    return out
