"""HDF5 datasets in robomimic's layout, written atomically and validated on open.

Layout::

    data                 attrs: total (int), env_args (JSON: task, env kwargs, b2m version)
    data/demo_<i>        attrs: num_samples, seed, success (+ grasp_success, drop_success)
      obs/image          (T, H, W, 3) uint8, gzip-compressed
      obs/gripper        (T, 1) float32
      actions            (T, 4) float32   the commands as issued
      rewards, dones     (T,)
      states/ee_pos      (T, 3) float32   ground truth, for metrics only
      states/object_pos  (T, 3) float32   ground truth, for metrics only
    mask/train, mask/valid                arrays of demo names (episode-level split)

``obs[t]`` is the observation that ``actions[t]`` was chosen from.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

import b2m

# key -> (trailing shape or None for "image", dtype)
EPISODE_KEYS: dict[str, tuple[tuple[int, ...] | None, type]] = {
    "obs/image": (None, np.uint8),
    "obs/gripper": ((1,), np.float32),
    "actions": ((4,), np.float32),
    "rewards": ((), np.float32),
    "dones": ((), np.bool_),
    "states/ee_pos": ((3,), np.float32),
    "states/object_pos": ((3,), np.float32),
}


class DatasetError(ValueError):
    """A dataset file that cannot be used; the message names the file and the problem."""


@dataclass
class Episode:
    """One episode's arrays (all of length T)."""

    name: str
    image: np.ndarray  # (T, H, W, 3) uint8
    gripper: np.ndarray  # (T, 1) float32
    actions: np.ndarray  # (T, 4) float32
    rewards: np.ndarray
    dones: np.ndarray
    ee_pos: np.ndarray  # (T, 3)
    object_pos: np.ndarray  # (T, 3)
    attrs: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays keyed as in the file (:data:`EPISODE_KEYS`), ready for :meth:`DatasetWriter.add`."""
        return {"obs/image": self.image, "obs/gripper": self.gripper, "actions": self.actions,
                "rewards": self.rewards, "dones": self.dones, "states/ee_pos": self.ee_pos,
                "states/object_pos": self.object_pos}


def _demo_sort_key(name: str) -> int:
    m = re.fullmatch(r"demo_(\d+)", name)
    return int(m.group(1)) if m else 1 << 30


class Dataset:
    """A validated, read-only view of a b2m HDF5 dataset. Use :func:`open_dataset`."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._f = _open_h5(self.path)
        try:
            self._validate()
        except Exception:
            self._f.close()
            raise

    # --------------------------------------------------------------- validation
    def _fail(self, problem: str, fix: str = "re-collect it with `b2m collect`") -> DatasetError:
        return DatasetError(f"{self.path}: {problem}; {fix}")

    def _validate(self) -> None:
        f = self._f
        if "data" not in f:
            raise self._fail("no 'data' group, so this is not a b2m/robomimic dataset")
        data = f["data"]
        for attr in ("total", "env_args"):
            if attr not in data.attrs:
                raise self._fail(f"'data' is missing the attribute {attr!r}")
        try:
            self.env_args: dict[str, Any] = json.loads(data.attrs["env_args"])
        except json.JSONDecodeError as e:
            raise self._fail(f"data.attrs['env_args'] is not valid JSON ({e})") from e
        self.episodes: list[str] = sorted(data.keys(), key=_demo_sort_key)
        if not self.episodes:
            raise self._fail("it holds no episodes")
        self.lengths: dict[str, int] = {}
        image_shape = None
        for name in self.episodes:
            g = data[name]
            if "num_samples" not in g.attrs:
                raise self._fail(f"data/{name} is missing the attribute 'num_samples'")
            T = int(g.attrs["num_samples"])
            for key, (trail, dtype) in EPISODE_KEYS.items():
                if key not in g:
                    raise self._fail(f"data/{name}/{key} is missing")
                ds = g[key]
                if ds.shape[:1] != (T,):
                    raise self._fail(f"data/{name}/{key} has {ds.shape[0]} rows, but num_samples is {T}")
                if trail is None:
                    if ds.ndim != 4 or ds.shape[3] != 3 or ds.dtype != np.uint8:
                        raise self._fail(
                            f"data/{name}/{key} has shape {ds.shape} {ds.dtype}; expected (T, H, W, 3) uint8"
                        )
                    if image_shape is None:
                        image_shape = ds.shape[1:]
                    elif ds.shape[1:] != image_shape:
                        raise self._fail(
                            f"data/{name}/{key} has images of {ds.shape[1:]}, others have {image_shape}"
                        )
                elif ds.shape[1:] != trail:
                    raise self._fail(f"data/{name}/{key} has shape {ds.shape}; expected (T, {', '.join(map(str, trail))})")
            self.lengths[name] = T
        self.image_shape: tuple[int, int, int] = tuple(image_shape)  # type: ignore[arg-type]
        if int(data.attrs["total"]) != sum(self.lengths.values()):
            raise self._fail(
                f"data.attrs['total'] is {int(data.attrs['total'])} but the episodes hold "
                f"{sum(self.lengths.values())} steps (an interrupted write?)"
            )
        if "mask" not in f or "train" not in f["mask"] or "valid" not in f["mask"]:
            raise self._fail("mask/train or mask/valid is missing")
        self.train = [n.decode() if isinstance(n, bytes) else str(n) for n in f["mask/train"][()]]
        self.valid = [n.decode() if isinstance(n, bytes) else str(n) for n in f["mask/valid"][()]]
        unknown = set(self.train + self.valid) - set(self.episodes)
        if unknown:
            raise self._fail(f"the masks name episodes that do not exist: {sorted(unknown)[:5]}")

    # --------------------------------------------------------------- access
    @property
    def task(self) -> str:
        return self.env_args["task"]

    @property
    def kind(self) -> str:
        """'demos' (task demonstrations) or 'explore' (task-agnostic data D')."""
        return self.env_args.get("kind", "demos")

    @property
    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.env_args.get("env_kwargs", {}))

    @property
    def num_steps(self) -> int:
        return sum(self.lengths.values())

    def attrs(self, name: str) -> dict[str, Any]:
        return {k: _py(v) for k, v in self._f[f"data/{name}"].attrs.items()}

    def episode(self, name: str) -> Episode:
        if name not in self.lengths:
            raise KeyError(f"{self.path}: no episode {name!r}; it has {self.episodes[0]}..{self.episodes[-1]}")
        g = self._f[f"data/{name}"]
        try:
            return Episode(
                name=name,
                image=g["obs/image"][()],
                gripper=g["obs/gripper"][()],
                actions=g["actions"][()],
                rewards=g["rewards"][()],
                dones=g["dones"][()],
                ee_pos=g["states/ee_pos"][()],
                object_pos=g["states/object_pos"][()],
                attrs=self.attrs(name),
            )
        except OSError as e:  # a corrupt chunk surfaces only when read
            raise self._fail(f"data/{name} cannot be read ({e})") from e

    def iter_episodes(self, names: list[str] | None = None) -> Iterator[Episode]:
        for n in names if names is not None else self.episodes:
            yield self.episode(n)

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "Dataset":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Dataset({str(self.path)!r}, task={self.task!r}, episodes={len(self.episodes)}, steps={self.num_steps})"


def _py(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, bytes):
        return v.decode()
    return v


def _open_h5(path: Path) -> h5py.File:
    if not path.exists():
        raise DatasetError(f"{path}: no such file; create it with `b2m collect demos` or `b2m collect explore`")
    if path.is_dir():
        what = "a run folder" if (path / "config.json").exists() else "a folder"
        raise DatasetError(f"{path}: is {what}, not a dataset; pass the .hdf5 file that `b2m collect` wrote")
    try:
        return h5py.File(path, "r")
    except OSError as e:
        raise DatasetError(
            f"{path}: not a readable HDF5 file (truncated or corrupt: {e}); re-collect it with `b2m collect`"
        ) from e


def open_dataset(path: str | os.PathLike) -> Dataset:
    """Open and validate a b2m dataset; raises :class:`DatasetError` naming the problem."""
    return Dataset(path)


# ------------------------------------------------------------------- writing
def episode_arrays(ep: dict[str, Any]) -> dict[str, np.ndarray]:
    """``ep``'s arrays as they will be stored (:data:`EPISODE_KEYS`' dtypes), or a ValueError naming what is wrong.

    Nothing is cast that would change a value: float images are refused, not truncated to black, and
    non-finite numbers are refused, since training would turn them into NaN weights.
    """
    missing = [k for k in EPISODE_KEYS if k not in ep]
    if missing:
        raise ValueError(f"episode is missing {', '.join(missing)}; an episode has the arrays "
                         f"{', '.join(EPISODE_KEYS)} (see the README's dataset layout)")
    T = len(ep["actions"])
    if T == 0:
        raise ValueError("episode has no steps (actions has 0 rows)")
    out = {}
    for key, (trail, dtype) in EPISODE_KEYS.items():
        raw = np.asarray(ep[key])
        if key == "obs/image":
            if raw.dtype != np.uint8:
                raise ValueError(f"obs/image is {raw.dtype}; expected uint8 pixels 0-255 (for floats in [0, 1], "
                                 "pass (255 * images).round().astype(np.uint8))")
            if raw.ndim != 4 or raw.shape[3] != 3 or raw.shape[1] != raw.shape[2]:
                raise ValueError(f"obs/image has shape {raw.shape}; expected (T, H, H, 3): square RGB frames")
        elif raw.shape[1:] not in (trail, tuple(d for d in trail if d != 1), (*trail, 1)):  # (T,) for (T, 1), ...
            raise ValueError(f"{key} has shape {raw.shape}; expected {(len(raw), *trail)} (T rows)")
        if raw.shape[0] != T:
            raise ValueError(f"{key} has {raw.shape[0]} rows, expected {T} (as many as actions)")
        if raw.dtype.kind not in "biuf":
            raise ValueError(f"{key} is {raw.dtype}; expected numbers")
        if raw.dtype.kind == "f" and not np.isfinite(raw).all():
            raise ValueError(f"{key} holds NaN or infinite values (first at row {int(np.argwhere(~np.isfinite(raw))[0][0])})")
        out[key] = raw.reshape(T, *trail) if trail is not None else raw
        out[key] = out[key].astype(dtype, copy=False)
    return out


class DatasetWriter:
    """Writes episodes to ``<out>.tmp`` and renames it to ``out`` on :meth:`finish`.

    An interrupted run leaves only the ``.tmp`` file, never a file that looks complete.
    """

    def __init__(self, out: str | os.PathLike, env_args: dict[str, Any], overwrite: bool = False) -> None:
        self.out = Path(out)
        if self.out.is_dir():
            raise ValueError(f"{self.out}: is a folder; --out names the .hdf5 file to write (say {self.out / 'data.hdf5'})")
        if self.out.exists() and not overwrite:
            raise FileExistsError(f"{self.out} exists; pass --overwrite to replace it, or choose another --out")
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.out.with_name(self.out.name + ".tmp")
        self._f = h5py.File(self.tmp, "w")
        self._data = self._f.create_group("data")
        self._env_args = {**env_args, "b2m_version": b2m.__version__}
        self._n = 0
        self._total = 0

    def set_env_args(self, env_args: dict[str, Any]) -> None:
        """Replace the env_args given at construction (written by finish), for writers opened before they are known."""
        self._env_args = {**env_args, "b2m_version": b2m.__version__}

    def add(self, ep: dict[str, np.ndarray], attrs: dict[str, Any]) -> str:
        """Append one episode: arrays keyed as :data:`EPISODE_KEYS`, T rows each. All of them are checked before
        anything is written, so a refused episode leaves the file as it was and the writer usable."""
        name = f"demo_{self._n}"
        arrays = episode_arrays(ep)
        T = len(arrays["actions"])
        g = self._data.create_group(name)
        for key, arr in arrays.items():
            if key == "obs/image":
                g.create_dataset(key, data=arr, compression="gzip", compression_opts=4,
                                 chunks=(min(T, 16), *arr.shape[1:]), shuffle=True)
            else:
                g.create_dataset(key, data=arr)
        g.attrs["num_samples"] = T
        for k, v in attrs.items():
            g.attrs[k] = v
        self._n += 1
        self._total += T
        return name

    def finish(self, valid_fraction: float, seed: int) -> Path:
        """Split the episodes at random (seeded) into mask/train and mask/valid, then rename into place."""
        names = np.array([f"demo_{i}" for i in range(self._n)])
        if self._n == 0:
            self.abort()
            raise ValueError(f"no episodes to write to {self.out}")
        rng = np.random.default_rng(seed)
        perm = rng.permutation(self._n)
        n_valid = max(1, round(valid_fraction * self._n)) if self._n > 1 else 0
        return self.finish_with_masks(names[perm[n_valid:]].tolist(), names[perm[:n_valid]].tolist())

    def finish_with_masks(self, train: list[str], valid: list[str]) -> Path:
        """Write the given episode-level split (names returned by :meth:`add`), then rename into place."""
        written = {f"demo_{i}" for i in range(self._n)}
        if self._n == 0 or (set(train) | set(valid)) - written or set(train) & set(valid):
            self.abort()
            raise ValueError(f"bad split for {self.out}: {len(train)} train and {len(valid)} valid names for "
                             f"{self._n} episodes (they must be written episodes, in one mask each)")
        train, valid = sorted(train, key=_demo_sort_key), sorted(valid, key=_demo_sort_key)
        mask = self._f.create_group("mask")
        mask.create_dataset("train", data=np.array(train, dtype="S"))
        mask.create_dataset("valid", data=np.array(valid, dtype="S"))
        self._data.attrs["total"] = self._total
        self._data.attrs["env_args"] = json.dumps(self._env_args)
        self._f.close()
        os.replace(self.tmp, self.out)
        return self.out

    def abort(self) -> None:
        try:
            self._f.close()
        finally:
            self.tmp.unlink(missing_ok=True)
