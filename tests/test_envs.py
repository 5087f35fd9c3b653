import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from b2m.envs import GYM_IDS, MAX_STEP, TASKS, make_env
from b2m.envs import scene


@pytest.mark.parametrize("name", sorted(TASKS))
def test_check_env(name):
    env = make_env(name)
    check_env(env, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("name", sorted(TASKS))
def test_spaces_and_dtypes(name):
    env = make_env(name)
    obs, info = env.reset(seed=3)
    assert env.action_space.shape == (4,) and env.action_space.dtype == np.float32
    assert obs["image"].shape == (64, 64, 3) and obs["image"].dtype == np.uint8
    assert obs["gripper"].shape == (1,) and obs["gripper"].dtype == np.float32
    assert set(obs) == {"image", "gripper"}  # no ground truth in the observation
    for k in ("ee_pos", "object_pos", "target_pos"):
        assert info[k].shape == (3,)
    assert isinstance(info["grasped"], bool) and isinstance(info["success"], bool)
    if name == "pick-and-drop":
        assert {"grasp_success", "drop_success"} <= set(info)
    assert np.allclose(info["ee_pos"], scene.HOME_POS, atol=1e-6)
    env.close()


@pytest.mark.parametrize("name", sorted(TASKS))
def test_seeded_determinism(name):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (25, 4)).astype(np.float32) * [MAX_STEP] * 3 + [0, 0, 0, 0.5]
    runs = []
    for _ in range(2):
        env = make_env(name)
        obs, info = env.reset(seed=11)
        frames, infos = [obs["image"]], [info["ee_pos"]]
        for a in actions:
            obs, *_, info = env.step(a)
            frames.append(obs["image"])
            infos.append(np.r_[info["ee_pos"], info["object_pos"]])
        runs.append((np.stack(frames), infos))
        env.close()
    assert np.array_equal(runs[0][0], runs[1][0])
    for a, b in zip(runs[0][1], runs[1][1]):
        assert np.array_equal(a, b)


def test_different_seeds_place_object_differently():
    env = make_env("pick-and-drop")
    p0 = env.reset(seed=0)[1]["object_pos"]
    p1 = env.reset(seed=1)[1]["object_pos"]
    assert not np.allclose(p0, p1)
    assert p0[0] < 0 and p1[0] < 0  # the first half of the table, away from the bin


@pytest.mark.parametrize("size", [96, 128])
def test_other_image_sizes(size):
    env = make_env("push", image_size=size)
    obs, _ = env.reset(seed=0)
    assert obs["image"].shape == (size, size, 3)


def test_gymnasium_ids():
    for name, gid in GYM_IDS.items():
        env = gym.make(gid)
        obs, _ = env.reset(seed=0)
        assert obs["image"].shape == (64, 64, 3)
        env.close()


def test_bad_inputs_are_clear():
    with pytest.raises(ValueError, match="pick-and-drop, push"):
        make_env("pick")
    with pytest.raises(ValueError, match="image_size must be one of"):
        make_env("push", image_size=50)
    env = make_env("push")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="4 finite floats"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))


def test_velocity_lag_and_workspace():
    lagged, direct = make_env("pick-and-drop"), make_env("pick-and-drop", lag_tau=0.0)
    moves = []
    for env in (lagged, direct):
        _, info0 = env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([MAX_STEP, 0, 0, 0], np.float32))
        moves.append(info["ee_pos"][0] - info0["ee_pos"][0])
    assert moves[0] < 0.95 * MAX_STEP  # the lagged arm makes less than the commanded displacement
    assert moves[1] > moves[0]
    env = lagged
    env.reset(seed=0)
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([MAX_STEP, MAX_STEP, MAX_STEP, 0], np.float32))
    assert np.all(info["ee_pos"] <= scene.WORKSPACE_HIGH + 0.005)


def test_push_gripper_is_always_closed():
    env = make_env("push")
    obs, _ = env.reset(seed=0)
    assert obs["gripper"][0] == 1.0
    obs, *_ = env.step(np.zeros(4, np.float32))
    assert obs["gripper"][0] == 1.0
