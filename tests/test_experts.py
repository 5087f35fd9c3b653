import numpy as np
import pytest

from b2m.data.collect import record_episode
from b2m.envs import make_env
from b2m.experts import EXPERTS, ExploreExpert, TeleopNoise, TeleopNoiseConfig, make_expert


@pytest.mark.parametrize("task", sorted(EXPERTS))
def test_demonstrators_succeed(task):
    env = make_env(task)
    wins = 0
    for seed in range(4):
        _, info = record_episode(env, make_expert(task, seed=seed), seed)
        wins += info["success"]
    assert wins >= 3


def _recorded_and_sent(inject_noise: float = 0.0):
    """A pick-and-drop demonstration, and the actions its env.step received."""
    env = make_env("pick-and-drop")
    received = []
    step = env.step

    def spy(action):
        received.append(np.array(action, np.float32))
        return step(action)

    env.step = spy
    ep, _ = record_episode(env, make_expert("pick-and-drop", seed=5), 5, inject_noise)
    return ep, np.stack(received)


def test_recorded_actions_equal_what_env_received():
    ep, sent = _recorded_and_sent()
    assert np.array_equal(ep["actions"], sent)


def test_injected_noise_moves_the_arm_but_the_labels_stay_the_demonstrators():
    ep, sent = _recorded_and_sent(inject_noise=0.01)
    noise = np.random.default_rng([5, 13]).normal(0.0, 0.01, (len(sent), 3))  # the episode's own stream
    assert np.allclose(sent[:, :3] - ep["actions"][:, :3], noise, atol=1e-6)  # executed = recorded + noise
    assert np.array_equal(sent[:, 3], ep["actions"][:, 3])  # the gripper is never noised


def test_teleop_noise_is_seeded_and_imperfect():
    cfg = TeleopNoiseConfig(hesitation_prob=0.2)
    a = TeleopNoise(cfg, np.random.default_rng(1))
    b = TeleopNoise(cfg, np.random.default_rng(1))
    cmd = np.array([0.01, -0.01, 0.0])
    xa = np.stack([a(cmd) for _ in range(50)])
    xb = np.stack([b(cmd) for _ in range(50)])
    assert np.array_equal(xa, xb)
    assert not np.allclose(xa, cmd)  # noise changes the command
    assert np.any(np.all(xa == 0, axis=1))  # hesitations and the dead zone give zeros
    off = TeleopNoise(TeleopNoiseConfig.off(), np.random.default_rng(1))
    assert np.allclose(off(cmd), cmd)


def test_explore_moves_gripper_and_toggles():
    env = make_env("pick-and-drop", max_episode_steps=150, terminate_on_success=False)
    ep, _ = record_episode(env, ExploreExpert(seed=0), 0)
    assert len(ep["actions"]) == 150
    assert np.allclose(ep["states/ee_pos"][0], env.reset(seed=0)[1]["ee_pos"])  # home pose
    assert len(np.unique(ep["actions"][:, 3])) == 2  # opens and closes


def test_explore_carry_prob_lifts_the_object_and_zero_keeps_the_default_stream():
    env = make_env("pick-and-drop", max_episode_steps=300, terminate_on_success=False)
    plain, _ = record_episode(env, ExploreExpert(seed=3), 3)
    zero, _ = record_episode(env, ExploreExpert(seed=3, carry_prob=0.0), 3)
    assert np.array_equal(plain["actions"], zero["actions"])  # the default D' does not change
    assert plain["states/object_pos"][:, 2].max() < 0.05  # random closes do not lift it here
    carry, _ = record_episode(env, ExploreExpert(seed=3, carry_prob=1.0), 3)
    lifted = carry["states/object_pos"][:, 2] > 0.05
    assert lifted.sum() >= 20  # grasped, lifted and carried for a while
    assert (carry["actions"][lifted, 3] == 1.0).mean() > 0.8  # carried closed (it falls for a few steps once let go)
    # every commanded step is one the arm can take, as in the default D' (E(s') = E(s) + a is learned from them)
    gap = lambda ep: np.linalg.norm(np.diff(ep["states/ee_pos"], axis=0) - ep["actions"][:-1, :3], axis=1).mean()
    assert gap(carry) < 1.5 * gap(plain) + 1e-3


def test_collect_explore_rejects_a_bad_carry_prob():
    from b2m.config import CollectExploreConfig

    with pytest.raises(ValueError, match="--carry-prob must be in"):
        CollectExploreConfig(out="x.hdf5", carry_prob=1.5)


def test_every_task_has_a_demonstrator():
    from b2m.envs import TASKS

    assert set(EXPERTS) == set(TASKS)


def _way_in_deg(ep) -> float:
    """Signed angle between the cylinder-to-tip direction at home and at the last step 4 cm or more out before the close."""
    close = int(np.argmax(ep["actions"][:, 3] >= 0.5))
    d = ep["states/ee_pos"][:close, :2] - ep["states/object_pos"][0, :2]
    h, v = d[0], d[np.flatnonzero(np.linalg.norm(d, axis=1) >= 0.04)[-1]]
    return float(np.degrees(np.arctan2(h[0] * v[1] - h[1] * v[0], h @ v)))


def test_via_radius_comes_in_from_every_side_and_zero_keeps_the_paper_demonstrations():
    env = make_env("pick-and-drop")
    plain, _ = record_episode(env, make_expert("pick-and-drop", seed=2), 2)
    zero, _ = record_episode(env, make_expert("pick-and-drop", seed=2, via_radius=0.0), 2)
    assert np.array_equal(plain["actions"], zero["actions"])
    straight, via, wins = [], [], 0
    for seed in range(12):
        straight.append(_way_in_deg(record_episode(env, make_expert("pick-and-drop", seed=seed), seed)[0]))
        ep, info = record_episode(env, make_expert("pick-and-drop", seed=seed, via_radius=0.06), seed)
        via.append(_way_in_deg(ep))
        wins += info["success"]
    assert wins >= 11  # the detour still ends in the bin
    assert max(map(abs, straight)) < 60  # straight in from home: always the start side
    assert sum(abs(a) >= 60 for a in via) >= 4  # a uniform bearing: about two thirds from other sides
    assert min(via) < -60 and max(via) > 60  # and from both of them


def test_via_radius_is_checked():
    from b2m.config import CollectDemosConfig

    with pytest.raises(ValueError, match="--via-radius must be in"):
        CollectDemosConfig(via_radius=-0.01)
    with pytest.raises(ValueError, match="pick-and-drop option"):
        CollectDemosConfig(task="push", via_radius=0.06)
    with pytest.raises(ValueError, match="pick-and-drop option"):
        make_expert("push", via_radius=0.06)
