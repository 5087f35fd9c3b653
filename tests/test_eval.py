import json
import math

import numpy as np
import pytest

from b2m.cli import main
from b2m.config import EvalConfig, PerturbationConfig
from b2m.envs import make_env
from b2m.evaluate.rollout import mcnemar_p, perturbation_action, wilson


def test_wilson_matches_known_values():
    # Textbook values (Wilson 1927; as statsmodels proportion_confint(method="wilson") gives).
    assert np.allclose(wilson(0, 10), (0.0, 0.27753), atol=1e-4)
    assert np.allclose(wilson(5, 10), (0.23659, 0.76341), atol=1e-4)
    assert np.allclose(wilson(10, 10), (0.72247, 1.0), atol=1e-4)
    # The bounds at 0/n and n/n are exact, so error bars (rate - lo, hi - rate) are never negative.
    for n in (1, 7, 100, 1000):
        assert wilson(0, n)[0] == 0.0 and wilson(n, n)[1] == 1.0


def test_mcnemar_p_matches_the_exact_binomial_test():
    # Two-sided exact binomial test of the discordant pairs at p = 1/2 (as scipy.stats.binomtest gives).
    assert mcnemar_p(0, 5) == 2 / 32
    assert np.isclose(mcnemar_p(1, 9), 22 / 1024)  # 2 * P(X <= 1), X ~ Binomial(10, 1/2)
    assert mcnemar_p(9, 1) == mcnemar_p(1, 9)
    assert mcnemar_p(3, 3) == 1.0 and mcnemar_p(0, 0) == 1.0
    with pytest.raises(ValueError, match=">= 0"):
        mcnemar_p(-1, 2)


def test_success_bars_at_zero_and_full_rates(tmp_path):
    from b2m.viz.plots import success_bars

    rows = [{"label": f"x {k}/100 BC", "rate": k / 100, "ci95": list(wilson(k, 100))} for k in (0, 37, 100)]
    out = success_bars(rows, tmp_path / "bars.png")
    assert out.stat().st_size > 0


def test_side_by_side_video_labels_and_pads_the_shorter_episode(tmp_path):
    import imageio.v3 as iio

    from b2m.viz.plots import side_by_side_video

    frame = np.zeros((64, 64, 3), np.uint8)
    left = {"frames": [frame] * 5, "trace": {"rho_bar": [1.0] * 5, "perturbed": [True, True, False, False, False]}}
    right = {"frames": [frame] * 3, "trace": {"rho_bar": [0.0] * 3, "perturbed": [True, False, False]}}
    out = iio.imread(side_by_side_video(left, right, tmp_path / "v.gif"), index=None)
    assert out.shape[:3] == (5, 3 * 64 + 8, 2 * 3 * 64 + 4)  # T = the longer episode; frames x3, the rho_bar bar, a gap
    assert out[:, :13].max() > 200  # the caption band has white text on every frame
    assert (out[0, -4:, :64] > 100).any() and not (out[0, -4:, -64:] > 100).any()  # rho_bar 1 drawn, 0 empty


@pytest.mark.parametrize("theta", [0.0, 0.6, 1.4])
def test_perturbation_moves_gripper_as_configured(theta):
    p = PerturbationConfig(magnitude=0.08, push_steps=20, pause_steps=9)
    env = make_env("pick-and-drop")
    _, info = env.reset(seed=0)
    start = info["ee_pos"].copy()
    for t in range(p.push_steps + p.pause_steps):
        a = perturbation_action(p, theta, t)
        assert a is not None and a[3] == 0.0  # gripper open
        _, _, _, _, info = env.step(a)
    assert perturbation_action(p, theta, p.push_steps + p.pause_steps) is None  # policy back in control
    d = info["ee_pos"] - start
    assert np.allclose(d[:2], 0.08 * np.array([math.cos(theta), math.sin(theta)]), atol=0.006)
    assert abs(d[2]) < 0.005


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_demos, tiny_explore):
    root = tmp_path_factory.mktemp("evalruns")
    enc, bc, den = root / "enc", root / "bc", root / "den"
    main(["train", "encoder", "--data", str(tiny_explore), "--out", str(enc), "--steps", "10", "--eval-every", "10",
          "--batch-size", "8"])
    main(["train", "policy", "--data", str(tiny_demos), "--out", str(bc), "--steps", "10", "--eval-every", "10",
          "--batch-size", "8"])
    main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(den), "--steps", "10",
          "--eval-every", "10", "--batch-size", "8"])
    return enc, bc, den


@pytest.mark.parametrize("condition", ["nominal", "perturbed"])
def test_eval_cli_each_condition(trained, tmp_path, condition):
    enc, bc, den = trained
    out = tmp_path / f"{condition}.json"
    assert main(["eval", "--task", "pick-and-drop", "--policy", str(bc), "--encoder", str(enc), "--density", str(den),
                 "--condition", condition, "--episodes", "2", "--workers", "1", "--out", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["episodes"] == 2 and set(s["rates"]) == {"grasp", "drop"}
    lo, hi = s["rates"]["drop"]["ci95"]
    assert 0 <= lo <= s["rates"]["drop"]["rate"] <= hi <= 1
    assert "rho_bar" in s
    calib = json.loads((bc / "config.json").read_text())["calibration"]  # the file says which thresholds it ran with
    assert s["gripper_thresholds"] == {"close": calib["gripper_threshold"], "release": calib["release_threshold"]}
    recs = [json.loads(line) for line in out.with_suffix(".jsonl").read_text().splitlines()]
    assert len(recs) == 2 and all({"seed", "length", "grasp_success", "drop_success"} <= set(r) for r in recs)
    if condition == "perturbed":
        assert all(0 <= r["theta"] < math.pi / 2 for r in recs)


def test_eval_record_writes_a_gif_per_recorded_episode(trained, tmp_path):
    import imageio.v3 as iio

    enc, bc, den = trained
    out = tmp_path / "bcr.json"
    assert main(["eval", "--task", "pick-and-drop", "--policy", str(bc), "--encoder", str(enc), "--density", str(den),
                 "--condition", "perturbed", "--episodes", "3", "--record", "2", "--workers", "1", "--out", str(out)]) == 0
    recs = [json.loads(line) for line in out.with_suffix(".jsonl").read_text().splitlines()]
    gifs = sorted(tmp_path.glob("bcr-ep*.gif"))
    assert [g.name for g in gifs] == [f"bcr-ep{r['episode']}.gif" for r in recs[:2]]
    for g, r in zip(gifs, recs):
        frames = iio.imread(g, index=None)
        assert frames.shape[0] == r["length"] and frames.shape[1] > 3 * 64  # upscaled frame + the rho_bar strip


def test_eval_expert_row(tmp_path):
    out = tmp_path / "expert.json"
    assert main(["eval", "--task", "push", "--expert", "--condition", "perturbed", "--episodes", "2",
                 "--workers", "1", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["method"] == "expert"


def test_time_limit_override(tmp_path):
    out = tmp_path / "short.json"
    assert main(["eval", "--task", "pick-and-drop", "--expert", "--episodes", "2", "--workers", "1",
                 "--max-episode-steps", "7", "--out", str(out)]) == 0
    recs = [json.loads(line) for line in out.with_suffix(".jsonl").read_text().splitlines()]
    assert [r["length"] for r in recs] == [7, 7]


def test_step_hook_sees_every_step_and_the_push():
    from b2m.evaluate.rollout import run_episode

    cfg = EvalConfig(task="pick-and-drop", expert=True, condition="perturbed", episodes=1, workers=1,
                     max_episode_steps=50)
    seen = []
    rec = run_episode(cfg, 0, env=make_env("pick-and-drop", max_episode_steps=50),
                      on_step=lambda t, info, a, pinfo, forced: seen.append((t, forced, a.copy())))
    assert [t for t, _, _ in seen] == list(range(rec["length"]))
    p = cfg.perturbation
    forced = [f for _, f, _ in seen]
    assert forced == [p.start_step <= t < p.start_step + p.push_steps + p.pause_steps for t in range(rec["length"])]
    push = np.array([a for t, f, a in seen if f and t < p.start_step + p.push_steps])
    assert np.allclose(push[:, 3], 0.0) and np.allclose(np.linalg.norm(push[:, :2], axis=1).sum(), p.magnitude, atol=1e-5)


class _Still:
    """An agent that always asks for no motion with the gripper open: what the arm does is the noise alone."""

    def reset(self, obs):
        pass

    def act(self, obs):
        return np.zeros(4, np.float32), {}


def test_action_noise_is_added_to_the_policys_steps_only_and_is_seeded():
    from b2m.evaluate.rollout import run_episode

    cfg = EvalConfig(task="pick-and-drop", policy="unused: the agent is passed in", condition="perturbed", episodes=1,
                     workers=1, max_episode_steps=60, action_noise=0.01)
    env = make_env("pick-and-drop", max_episode_steps=60)
    runs = []
    for _ in range(2):
        seen = []
        run_episode(cfg, 0, agent=_Still(), env=env, on_step=lambda t, info, a, pinfo, forced: seen.append((forced, a.copy())))
        runs.append(seen)
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(*runs))  # same seed, same draws
    seen = runs[0]
    draws = np.random.default_rng([cfg.seed, 0, 13]).normal(0.0, 0.01, (len(seen), 3))
    p = cfg.perturbation
    for t, (forced, a) in enumerate(seen):
        if forced:  # the push and the pause are the protocol's, untouched
            assert np.array_equal(a, perturbation_action(p, _theta(cfg), t))
        else:
            assert np.allclose(a[:3], draws[t], atol=1e-7) and a[3] == 0.0
    free = np.array([a[:3] for f, a in seen if not f])
    assert len(free) == 60 - p.push_steps - p.pause_steps and 0.007 < free.std() < 0.013


def _theta(cfg):
    """The push direction episode 0 of ``cfg`` draws (as run_episode does)."""
    p = cfg.perturbation
    return float(np.random.default_rng([cfg.seed, 0, 7]).uniform(p.theta_low, p.theta_high))


def test_push_after_the_grasp_keeps_the_object_in_hand():
    from b2m.evaluate.rollout import run_episode

    from b2m.config import CARRY_PUSH

    p = PerturbationConfig(**CARRY_PUSH)
    cfg = EvalConfig(task="pick-and-drop", expert=True, condition="perturbed", episodes=1, workers=1, perturbation=p)
    seen = []
    rec = run_episode(cfg, 0, env=make_env("pick-and-drop"),
                      on_step=lambda t, info, a, pinfo, forced: seen.append((t, forced, a.copy(), info["grasped"])))
    first_held = next(t for t, _, _, held in seen if held)
    start = first_held + p.start_step
    assert rec["push_start"] == start
    assert [f for _, f, _, _ in seen] == [start <= t < start + p.push_steps + p.pause_steps for t in range(len(seen))]
    forced = [(a, held) for _, f, a, held in seen if f]
    assert all(a[3] == 1.0 and held for a, held in forced)  # the gripper stays closed and the cylinder in hand
    d = np.array(rec["push_displacement"])
    assert np.allclose(d[:2], p.magnitude * np.array([math.cos(rec["theta"]), math.sin(rec["theta"])]), atol=0.01)
    from b2m.evaluate.rollout import summarize

    assert summarize(cfg, [rec, {**rec, "push_start": None}])["pushed_episodes"] == 1


def test_perturbation_and_rollout_options_are_checked():
    from b2m.config import CollectRolloutsConfig

    with pytest.raises(ValueError, match="trigger must be 'step' or 'grasp'"):
        PerturbationConfig(trigger="contact")
    with pytest.raises(ValueError, match="gripper must be 'open' or 'hold'"):
        PerturbationConfig(gripper="closed")
    with pytest.raises(ValueError, match="the push must open the episode"):
        CollectRolloutsConfig(policy="runs/bc", condition="perturbed", perturbation=PerturbationConfig(trigger="grasp"))


def test_worker_count_does_not_change_results(trained, tmp_path):
    enc, bc, den = trained
    outs = []
    for w in (1, 2):
        out = tmp_path / f"w{w}.json"
        assert main(["eval", "--task", "pick-and-drop", "--policy", str(bc), "--encoder", str(enc), "--density", str(den),
                     "--condition", "perturbed", "--episodes", "2", "--workers", str(w), "--action-noise", "0.005",
                     "--out", str(out)]) == 0
        outs.append(out.with_suffix(".jsonl").read_text())
    assert outs[0] == outs[1]


def test_a_pool_kept_across_evaluations_gives_fresh_workers_results(trained, tmp_path):
    # b2m reproduce runs every cell through one EvalPool, whose workers keep the agents and envs
    # they built; a run retrained in place must be reloaded, not served from that cache.
    import shutil

    from safetensors.torch import load_file, save_file

    from b2m.evaluate.rollout import EvalPool, evaluate

    enc, bc, den = trained
    bc2 = tmp_path / "bc"
    shutil.copytree(bc, bc2)

    def cfg(name, **kw):
        return EvalConfig(task="pick-and-drop", policy=bc2, episodes=3, workers=1, out=tmp_path / f"{name}.json", **kw)

    cells = [cfg("a", encoder=enc, density=den, condition="perturbed"), cfg("b"), cfg("c", encoder=enc, density=den)]
    fresh = [evaluate(c)[1] for c in cells]
    with EvalPool(2) as pool:
        pooled = [evaluate(c, pool=pool)[1] for c in cells]
        assert pooled == fresh
        weights = {k: v + 0.1 * v.std() if v.numel() > 1 else v for k, v in load_file(bc2 / "model.safetensors").items()}
        save_file(weights, bc2 / "model.safetensors", metadata={"format": "pt"})
        retrained = evaluate(cells[2], pool=pool)[1]
    assert retrained == evaluate(cells[2])[1]
    # BC's actions moved the arm elsewhere, so the gate saw other states: the new weights ran.
    assert [r["rho_bar_mean"] for r in retrained] != [r["rho_bar_mean"] for r in pooled[2]]


def test_corrupt_run_fails_at_once_with_workers(trained, tmp_path, capsys):
    # A truncated checkpoint used to fail inside every spawned worker, which mp.Pool respawned forever.
    import shutil

    enc, bc, den = trained
    bad = tmp_path / "den"
    shutil.copytree(den, bad)
    blob = (bad / "model.safetensors").read_bytes()
    (bad / "model.safetensors").write_bytes(blob[: len(blob) // 2])
    out = tmp_path / "x.json"
    assert main(["eval", "--task", "pick-and-drop", "--policy", str(bc), "--encoder", str(enc), "--density", str(bad),
                 "--episodes", "2", "--workers", "2", "--out", str(out)]) == 2
    assert "model.safetensors: cannot be loaded into a density model" in capsys.readouterr().err
    assert not out.exists() and not out.with_suffix(".jsonl").exists()


def test_runs_of_another_task_are_refused(trained, tmp_path, capsys):
    enc, bc, den = trained  # trained on pick-and-drop demonstrations
    out = tmp_path / "x.json"
    assert main(["eval", "--task", "push", "--policy", str(bc), "--episodes", "2", "--workers", "1",
                 "--out", str(out)]) == 2
    assert "trained on 'pick-and-drop' demonstrations, not 'push'; pass --task pick-and-drop" in capsys.readouterr().err
    assert not out.exists()


def test_eval_out_that_is_a_folder_is_refused_before_the_episodes(trained, tmp_path, capsys):
    enc, bc, den = trained
    assert main(["eval", "--task", "pick-and-drop", "--policy", str(bc), "--episodes", "2", "--workers", "1",
                 "--out", str(tmp_path)]) == 2
    assert "is a folder; --out names the summary JSON to write" in capsys.readouterr().err


def test_a_density_of_another_task_than_the_policy_is_refused(trained, tiny_push, tmp_path):
    import b2m

    enc, bc, _ = trained  # BC trained on pick-and-drop demonstrations
    den = tmp_path / "den-push"
    assert main(["train", "density", "--data", str(tiny_push), "--encoder", str(enc), "--out", str(den), "--steps",
                 "2", "--eval-every", "2", "--batch-size", "8"]) == 0
    with pytest.raises(ValueError, match="a policy trained on 'pick-and-drop' demonstrations, but .* is a density "
                                         "of 'push' demonstrations"):
        b2m.load_policy(bc, encoder=enc, density=den)


def test_eval_config_errors():
    with pytest.raises(ValueError, match="exactly one of --policy RUN or --expert"):
        EvalConfig()
    with pytest.raises(ValueError, match="'nominal' or 'perturbed'"):
        EvalConfig(expert=True, condition="windy")
    with pytest.raises(ValueError, match="--max-episode-steps must be >= 1"):
        EvalConfig(expert=True, max_episode_steps=0)
    for bad in (-0.01, float("nan")):
        with pytest.raises(ValueError, match="--action-noise must be a finite std >= 0"):
            EvalConfig(expert=True, action_noise=bad)


def test_capture_keeps_only_the_steps_the_policy_chose():
    from b2m.evaluate.rollout import STEP_KEYS, run_episode

    cfg = EvalConfig(task="pick-and-drop", expert=True, condition="perturbed", episodes=1, workers=1)
    seen = []
    rec = run_episode(cfg, 0, env=make_env("pick-and-drop"), capture=True,
                      on_step=lambda t, info, a, pinfo, forced: seen.append((forced, a.copy(), info["ee_pos"].copy())))
    steps = rec["steps"]
    p = cfg.perturbation
    assert rec["takeover_step"] == p.start_step + p.push_steps + p.pause_steps
    chosen = [(a, ee) for forced, a, ee in seen if not forced]
    assert set(steps) == set(STEP_KEYS) and all(len(v) == len(chosen) == rec["length"] - rec["takeover_step"]
                                                 for v in steps.values())
    assert np.allclose(steps["actions"], [a for a, _ in chosen]) and np.allclose(steps["states/ee_pos"],
                                                                               [ee for _, ee in chosen])
    assert steps["obs/image"].dtype == np.uint8 and steps["dones"][-1] and not steps["dones"][:-1].any()


def test_recorded_trace_keeps_the_gripper_of_every_frame():
    from dataclasses import replace

    from b2m.evaluate.rollout import run_episode

    cfg = EvalConfig(task="pick-and-drop", expert=True, condition="nominal", episodes=1, workers=1)
    rec = run_episode(replace(cfg, record=1), 0, env=make_env("pick-and-drop"))
    tr = rec["trace"]
    assert len(tr["gripper"]) == len(rec["frames"]) == rec["length"]
    assert set(tr["gripper"]) == {0.0, 1.0} and tr["gripper"][0] == 0.0  # the demonstrator grasps, then releases


def test_collect_rollouts_appends_to_the_demonstrations(trained, tiny_demos, tiny_push, tmp_path):
    from b2m.data import open_dataset

    enc, bc, den = trained
    out = tmp_path / "with-rollouts.hdf5"
    args = ["collect", "rollouts", "--policy", str(bc), "--encoder", str(enc), "--density", str(den),
            "--demos", str(tiny_demos), "--episodes", "2", "--workers", "1", "--keep-failures", "--out", str(out)]
    assert main(args) == 0
    with open_dataset(tiny_demos) as ds:
        n_demos, valid = len(ds.episodes), len(ds.valid)
    with open_dataset(out) as ds:
        assert len(ds.episodes) == n_demos + 2 and len(ds.valid) == valid  # the rollouts all go to train
        rollouts = [ds.attrs(n) for n in ds.episodes[n_demos:]]
        assert all(a["source"] == "rollout:bc+r:perturbed" and a["takeover_step"] == 44 for a in rollouts)
        assert set(ds.episodes[n_demos:]) <= set(ds.train)
        assert ds.env_args["rollouts"][0]["episodes"] == 2
    capped = tmp_path / "capped.hdf5"
    assert main([*args[:-2], "--max-kept", "1", "--out", str(capped)]) == 0
    with open_dataset(capped) as ds:
        assert len(ds.episodes) == n_demos + 1
    assert main(args) == 2  # exists: refused before any rollout runs
    bad = [*args[:-2], "--out", str(tmp_path / "bad.hdf5")]
    bad[bad.index(str(tiny_demos))] = str(tiny_push)
    assert main(bad) == 2 and not (tmp_path / "bad.hdf5").exists()


def test_forced_spans_mark_each_push():
    from b2m.viz.plots import forced_spans

    assert forced_spans([True, True, False, False]) == [(0, 2)]  # the authors' push opens the episode
    assert forced_spans([False, True, True, False, True]) == [(1, 3), (4, 5)]
    assert forced_spans([False, False]) == []


def test_a_grasp_triggered_push_that_never_happens_is_reported(tmp_path, capsys):
    out = tmp_path / "push.json"
    assert main(["eval", "--task", "push", "--expert", "--condition", "perturbed", "--perturbation.trigger", "grasp",
                 "--episodes", "2", "--workers", "1", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["pushed_episodes"] == 0
    assert "none was pushed" in capsys.readouterr().err
