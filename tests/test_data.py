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
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.json").write_text("{}")
    with pytest.raises(DatasetError, match="is a run folder, not a dataset"):  # `b2m inspect runs/bc` by mistake
        open_dataset(tmp_path / "run")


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


def test_writer_refuses_a_bad_episode_before_writing_and_stays_usable(tmp_path):
    from b2m.data import DatasetWriter

    T = 4

    def episode(**over):
        ep = {"obs/image": np.full((T, 64, 64, 3), 7, np.uint8), "obs/gripper": np.zeros(T),  # (T,) is taken as (T, 1)
              "actions": np.zeros((T, 4), np.float32), "rewards": np.zeros(T), "dones": np.zeros(T, bool),
              "states/ee_pos": np.zeros((T, 3)), "states/object_pos": np.zeros((T, 3))}
        return {**ep, **over}

    w = DatasetWriter(tmp_path / "d.hdf5", env_args={"task": "my-robot", "kind": "demos"})
    bad = {"a float image would be cast to black": (episode(**{"obs/image": np.full((T, 64, 64, 3), 0.5)}), "uint8"),
           "NaN": (episode(actions=np.full((T, 4), np.nan)), "NaN or infinite"),
           "3-D actions": (episode(actions=np.zeros((T, 3))), r"expected \(4, 4\)"),
           "other lengths": (episode(rewards=np.zeros(T + 1)), "rows, expected 4"),
           "not square": (episode(**{"obs/image": np.zeros((T, 64, 48, 3), np.uint8)}), "square"),
           "missing": ({k: v for k, v in episode().items() if k != "dones"}, "missing dones")}
    for what, (ep, msg) in bad.items():
        with pytest.raises(ValueError, match=msg):
            w.add(ep, attrs={})
    assert w.add(episode(), attrs={}) == "demo_0" and w.add(episode(), attrs={}) == "demo_1"
    w.finish(valid_fraction=0.5, seed=0)
    with open_dataset(tmp_path / "d.hdf5") as ds:
        assert ds.episodes == ["demo_0", "demo_1"]
        assert ds.episode("demo_0").gripper.shape == (T, 1) and (ds.episode("demo_0").image == 7).all()
