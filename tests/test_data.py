import shutil

import h5py
import numpy as np
import pytest

from b2m.data import DatasetError, open_dataset
from b2m.envs import scene

ROBOMIMIC_KEYS = ["obs/image", "obs/gripper", "actions", "rewards", "dones", "states/ee_pos", "states/object_pos"]


def test_round_trip_keeps_robomimic_layout(tiny_demos):
    with h5py.File(tiny_demos, "r") as f:
        assert "total" in f["data"].attrs and "env_args" in f["data"].attrs
        assert "mask/train" in f and "mask/valid" in f
        g = f["data/demo_0"]
        for k in ROBOMIMIC_KEYS:
            assert k in g
        assert {"num_samples", "seed", "success", "grasp_success", "drop_success"} <= set(g.attrs)
        assert g["obs/image"].compression == "gzip"
    with open_dataset(tiny_demos) as ds:
        assert ds.task == "pick-and-drop"
        assert len(ds.episodes) == 6 and set(ds.train) | set(ds.valid) == set(ds.episodes)
        assert not set(ds.train) & set(ds.valid)
        ep = ds.episode(ds.episodes[0])
        T = len(ep)
        assert ep.image.shape == (T, 64, 64, 3) and ep.image.dtype == np.uint8
        assert ep.actions.shape == (T, 4) and ep.actions.dtype == np.float32
        assert ep.gripper.shape == (T, 1)
        assert ds.num_steps == sum(ds.lengths.values())
        assert ep.attrs["success"]


def test_missing_file(tmp_path):
    with pytest.raises(DatasetError, match="no such file"):
        open_dataset(tmp_path / "nope.hdf5")


def test_truncated_file(tiny_demos, tmp_path):
    bad = tmp_path / "trunc.hdf5"
    data = tiny_demos.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="trunc.hdf5.*(truncated|corrupt|cannot be read)"):
        with open_dataset(bad) as ds:
            for ep in ds.iter_episodes():
                pass


def test_missing_key(tiny_demos, tmp_path):
    bad = tmp_path / "missing.hdf5"
    shutil.copy(tiny_demos, bad)
    with h5py.File(bad, "a") as f:
        del f["data/demo_1/actions"]
    with pytest.raises(DatasetError, match=r"missing.hdf5: data/demo_1/actions is missing"):
        open_dataset(bad)


def test_shape_mismatch(tiny_demos, tmp_path):
    bad = tmp_path / "shape.hdf5"
    shutil.copy(tiny_demos, bad)
    with h5py.File(bad, "a") as f:
        a = f["data/demo_0/actions"][()]
        del f["data/demo_0/actions"]
        f["data/demo_0/actions"] = a[:, :3]
    with pytest.raises(DatasetError, match="shape.hdf5: data/demo_0/actions has shape"):
        open_dataset(bad)


def test_explore_covers_workspace(tiny_explore):
    with open_dataset(tiny_explore) as ds:
        ee = np.concatenate([ep.ee_pos for ep in ds.iter_episodes()])
    lo, hi = scene.WORKSPACE_LOW[:2], scene.WORKSPACE_HIGH[:2]
    cells = np.floor((ee[:, :2] - lo) / (hi - lo) * 4).clip(0, 3).astype(int)
    covered = len({tuple(c) for c in cells})
    assert covered >= 0.8 * 16, f"explore covered only {covered}/16 cells"
