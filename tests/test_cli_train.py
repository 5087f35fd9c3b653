"""Smoke tests: every train command end to end on tiny data with tiny budgets."""

import json

import numpy as np
import pytest

import b2m
from b2m.cli import main
from b2m.envs import make_env
from b2m.recovery import AugmentedPolicy, BCAgent


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_demos, tiny_explore):
    root = tmp_path_factory.mktemp("runs")
    enc, bc, den = root / "enc", root / "bc", root / "den"
    assert main(["train", "encoder", "--data", str(tiny_explore), "--out", str(enc), "--steps", "30",
                 "--eval-every", "15", "--batch-size", "16", "--diagnose-data", str(tiny_demos)]) == 0
    assert main(["train", "policy", "--data", str(tiny_demos), "--out", str(bc), "--steps", "20",
                 "--eval-every", "10", "--batch-size", "16"]) == 0
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(den),
                 "--steps", "20", "--eval-every", "10", "--batch-size", "16"]) == 0
    return enc, bc, den


def test_run_folders_are_complete(runs):
    for run in runs:
        for name in ("config.json", "model.safetensors", "metrics.json"):
            assert (run / name).stat().st_size > 0, f"{run}/{name}"
        m = json.loads((run / "metrics.json").read_text())
        assert m["train"] and m["valid"] and m["best_step"] is not None
    enc, _, den = runs
    diag = json.loads((enc / "diagnostics.json").read_text())
    assert "demos:pick-and-drop" in diag["datasets"] and (enc / "latent_map.png").stat().st_size > 0
    calib = json.loads((den / "config.json").read_text())["calibration"]
    assert np.isfinite(calib["eps_log"]) and calib["eta"] > 0
    grip = json.loads((runs[1] / "config.json").read_text())["calibration"]
    assert 0 < grip["gripper_threshold"] < 1 and grip["close_moments"] >= 0
    assert 0 < grip["release_threshold"] < 1 and grip["carry_frames"] >= 0


def test_policies_act_in_the_env(runs):
    enc, bc, den = runs
    env = make_env("pick-and-drop")
    for policy in (b2m.load_policy(bc), b2m.load_policy(bc, encoder=enc, density=den)):
        obs, _ = env.reset(seed=0)
        policy.reset(obs)
        for _ in range(3):
            action, info = policy.act(obs)
            assert action.shape == (4,) and action.dtype == np.float32 and np.all(np.isfinite(action))
            assert env.action_space.contains(action)
            assert "bc_action" in info
            obs, *_ = env.step(action)
        if isinstance(policy, AugmentedPolicy):
            assert {"log_rho", "rho_bar", "z", "recovery_action", "zero_gradient"} <= set(info)
            assert 0 <= info["rho_bar"] <= 1
        else:
            assert isinstance(policy, BCAgent)


def test_resume_continues_to_more_steps(runs, tiny_demos, tmp_path):
    out = tmp_path / "bc"
    args = ["train", "policy", "--data", str(tiny_demos), "--out", str(out), "--eval-every", "5", "--batch-size", "8"]
    assert main(args + ["--steps", "5"]) == 0
    assert main(args + ["--steps", "5"]) == 2  # refuses to clobber a run
    assert main(args + ["--steps", "10", "--resume"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert [v["step"] for v in m["valid"]] == [5, 10]


def test_resumed_run_equals_uninterrupted(tiny_demos, tmp_path, monkeypatch):
    import b2m.train.policy as tp

    base = ["train", "policy", "--data", str(tiny_demos), "--eval-every", "4", "--batch-size", "8", "--steps", "8"]
    assert main(base + ["--out", str(tmp_path / "a")]) == 0
    real, calls = tp.random_shift, {"n": 0}

    def interrupt_at_step_6(*a, **k):
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt  # Ctrl-C after the step-4 checkpoint
        return real(*a, **k)

    monkeypatch.setattr(tp, "random_shift", interrupt_at_step_6)
    assert main(base + ["--out", str(tmp_path / "b")]) == 130
    monkeypatch.setattr(tp, "random_shift", real)
    assert main(base + ["--out", str(tmp_path / "b"), "--resume"]) == 0
    a = (tmp_path / "a" / "last.safetensors").read_bytes()
    b = (tmp_path / "b" / "last.safetensors").read_bytes()
    assert a == b


def test_mismatched_runs_are_refused(runs, tiny_demos, capsys):
    enc, bc, den = runs
    with pytest.raises(ValueError, match="both encoder and density"):
        b2m.load_policy(bc, encoder=enc)
    with pytest.raises(ValueError, match="'density' run, but a 'policy' run"):
        b2m.load_policy(den)
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(bc), "--out", "/tmp/x"]) == 2
    assert "'policy' run, but a 'encoder' run was expected" in capsys.readouterr().err
