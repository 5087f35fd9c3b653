"""Episodes of a dataset concatenated into flat arrays, for training."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from b2m.data.dataset import Dataset


@dataclass
class FlatEpisodes:
    """Episodes stacked along time: episode e spans ``starts[e]:starts[e] + lengths[e]``."""

    names: list[str]
    images: torch.Tensor  # (N, H, W, 3) uint8
    gripper: torch.Tensor  # (N, 1)
    actions: torch.Tensor  # (N, 4)
    ee_pos: np.ndarray  # (N, 3)
    starts: np.ndarray  # (E,)
    lengths: np.ndarray  # (E,)

    @classmethod
    def load(cls, ds: Dataset, names: list[str]) -> "FlatEpisodes":
        if not names:
            raise ValueError(f"{ds.path}: no episodes selected (is mask/train or mask/valid empty?)")
        eps = [ds.episode(n) for n in names]
        lengths = np.array([len(e) for e in eps])
        return cls(
            names=list(names),
            images=torch.from_numpy(np.concatenate([e.image for e in eps])),
            gripper=torch.from_numpy(np.concatenate([e.gripper for e in eps])),
            actions=torch.from_numpy(np.concatenate([e.actions for e in eps])),
            ee_pos=np.concatenate([e.ee_pos for e in eps]),
            starts=np.concatenate([[0], np.cumsum(lengths)[:-1]]),
            lengths=lengths,
        )

    @property
    def episode_of(self) -> np.ndarray:
        """(N,) episode index of every step."""
        return np.repeat(np.arange(len(self.lengths)), self.lengths)

    @property
    def first_index(self) -> np.ndarray:
        """(N,) flat index of the first step of every step's episode."""
        return self.starts[self.episode_of]

    def ever_closed(self) -> np.ndarray:
        """(N,) whether the gripper was closed at this step or any earlier one of its episode."""
        closed = self.gripper[:, 0].numpy() >= 0.5
        out = np.zeros(len(closed), bool)
        for s, n in zip(self.starts, self.lengths):
            out[s:s + n] = np.maximum.accumulate(closed[s:s + n])
        return out

    def to_float(self, idx) -> torch.Tensor:
        """Images at ``idx`` as (B, 3, H, W) float in [0, 1], channels_last."""
        x = self.images[idx].permute(0, 3, 1, 2).float().div_(255.0)  # (B, 3, H, W)
        return x.contiguous(memory_format=torch.channels_last)
