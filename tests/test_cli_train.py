"""Smoke tests: every train command end to end on tiny data with tiny budgets."""

import json
import shutil

import numpy as np
import pytest
import torch

import b2m
from b2m.cli import main
from b2m.config import DiagnoseDensityConfig, EnsembleDensityConfig
from b2m.envs import make_env
from b2m.models.checkpoint import save_model
from b2m.models.encoder import Encoder, EncoderConfig
from b2m.recovery import AugmentedPolicy, BCAgent, Recovery, RecoveryWrapper


@pytest.fixture(scope="module")
def runs(tmp_path_factory, tiny_demos, tiny_explore):
    root = tmp_path_factory.mktemp("runs")
    enc, bc, den = root / "enc", root / "bc", root / "den"
    assert main(["train", "encoder", "--data", str(tiny_explore), "--out", str(enc), "--steps", "30",
                 "--eval-every", "15", "--batch-size", "16", "--channels", "16", "--augment-shift", "2",
                 "--diagnose-data", str(tiny_demos)]) == 0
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
    assert json.loads((enc / "config.json").read_text())["model"]["channels"] == 16  # --channels, read back on load
    diag = json.loads((enc / "diagnostics.json").read_text())
    assert "demos:pick-and-drop" in diag["datasets"] and (enc / "latent_map.png").stat().st_size > 0
    calib = json.loads((den / "config.json").read_text())["calibration"]
    assert np.isfinite(calib["eps_log"]) and calib["eta"] > 0
    tail = calib["tail"]  # the held-out steps below eps, and the episode that holds the most of them
    assert 0 < tail["top_steps"] <= tail["steps_below"] and 1 <= tail["episodes_below"] <= tail["steps_below"]
    from b2m.train.density import describe
    assert tail["held_out_episodes"] == 1 and "warning" not in describe(calib)  # no other episode to blame it on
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


def test_three_phase_density_trains_and_acts(runs, tiny_demos, tmp_path):
    enc, bc, _ = runs
    den = tmp_path / "den3"
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(den),
                 "--steps", "4", "--eval-every", "2", "--batch-size", "16", "--phases", "3", "--warmup-steps", "2", "--hidden", "8"]) == 0
    cfg = json.loads((den / "config.json").read_text())
    assert cfg["model"]["phases"] == 3 and cfg["train"]["warmup_steps"] == 2 and cfg["model"]["hidden"] == 8
    policy = b2m.load_policy(bc, encoder=enc, density=den)
    assert policy.density.cfg.phases == 3 and policy.density.fc1.out_features == 8
    env = make_env("pick-and-drop")
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    for _ in range(3):
        action, info = policy.act(obs)
        assert env.action_space.contains(action) and np.isfinite(info["log_rho"])
        obs, *_ = env.step(action)


def test_mixture_head_policy_trains_calibrates_and_acts(runs, tiny_demos, tmp_path, capsys):
    enc, _, den = runs
    bc = tmp_path / "bc-modes"
    assert main(["train", "policy", "--data", str(tiny_demos), "--out", str(bc), "--steps", "6", "--eval-every", "3",
                 "--batch-size", "8", "--action-modes", "3"]) == 0
    cfg = json.loads((bc / "config.json").read_text())
    assert cfg["model"]["action_modes"] == 3 and cfg["train"]["action_modes"] == 3
    assert 0 < cfg["calibration"]["gripper_threshold"] < 1
    assert {"xyz_nll", "xyz_mse", "gripper"} <= set(json.loads((bc / "metrics.json").read_text())["valid"][-1])
    env = make_env("pick-and-drop")
    for policy in (b2m.load_policy(bc), b2m.load_policy(bc, encoder=enc, density=den)):
        assert policy.bc.cfg.action_modes == 3
        obs, _ = env.reset(seed=0)
        policy.reset(obs)
        for _ in range(3):
            action, info = policy.act(obs)
            assert env.action_space.contains(action) and np.all(np.isfinite(info["bc_action"]))
            obs, *_ = env.step(action)
    with pytest.raises(SystemExit):
        main(["train", "policy", "--data", str(tiny_demos), "--out", str(tmp_path / "bad"), "--action-modes", "0"])
    assert "--action-modes must be in [1, 32]" in capsys.readouterr().err and not (tmp_path / "bad").exists()


def test_mean_image_density_stores_its_o0_mean_and_acts(runs, tiny_demos, tmp_path):
    from b2m.data import open_dataset

    enc, bc, _ = runs
    den = tmp_path / "den-mi"
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(den),
                 "--steps", "4", "--eval-every", "2", "--batch-size", "16", "--o0-mean-image"]) == 0
    policy = b2m.load_policy(bc, encoder=enc, density=den)
    assert policy.density.cfg.o0_mean_image
    with open_dataset(tiny_demos) as ds:  # the buffer is the mean of the training episodes' first images
        firsts = np.stack([ep.image[0] for ep in ds.iter_episodes(ds.train)]).astype(np.float64) / 255
    np.testing.assert_allclose(policy.density.o0_mean[0].permute(1, 2, 0).numpy(), firsts.mean(0), atol=1e-5)
    env = make_env("pick-and-drop")
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    action, info = policy.act(obs)
    assert env.action_space.contains(action) and np.isfinite(info["log_rho"])


def test_resume_continues_to_more_steps(runs, tiny_demos, tmp_path):
    out = tmp_path / "bc"
    args = ["train", "policy", "--data", str(tiny_demos), "--out", str(out), "--eval-every", "5", "--batch-size", "8"]
    assert main(args + ["--steps", "5"]) == 0
    assert main(args + ["--steps", "5"]) == 2  # refuses to clobber a run
    assert main(args + ["--steps", "10", "--resume"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert [v["step"] for v in m["valid"]] == [5, 10]


def test_density_resume_refuses_a_retrained_encoder(runs, tiny_demos, tmp_path, capsys):
    import shutil

    enc = tmp_path / "enc"
    shutil.copytree(runs[0], enc)
    args = ["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(tmp_path / "d"),
            "--eval-every", "2", "--batch-size", "16"]
    assert main(args + ["--steps", "2"]) == 0
    save_model(enc, "encoder", Encoder(EncoderConfig()), {})  # the same folder, other weights
    assert main(args + ["--steps", "4", "--resume"]) == 2
    assert "--resume would mix two latent spaces" in capsys.readouterr().err


def test_bc_and_density_refuse_exploration_data(runs, tiny_explore, tmp_path, capsys):
    enc = runs[0]
    assert main(["train", "policy", "--data", str(tiny_explore), "--out", str(tmp_path / "bc"), "--steps", "2"]) == 2
    assert main(["train", "density", "--data", str(tiny_explore), "--encoder", str(enc), "--out", str(tmp_path / "d"),
                 "--steps", "2"]) == 2
    err = capsys.readouterr().err
    assert "is 'explore' data, but BC imitates task demonstrations" in err
    assert "is 'explore' data, but the density is fitted to task demonstrations" in err
    assert not (tmp_path / "bc" / "model.safetensors").exists()


def test_overwrite_with_unusable_data_keeps_the_run_that_was_there(runs, tiny_demos, tiny_explore, tmp_path, capsys):
    bc = runs[1]
    kept = tmp_path / "bc"
    shutil.copytree(bc, kept)
    before = {f.name: f.read_bytes() for f in kept.iterdir() if f.is_file()}
    assert main(["train", "policy", "--data", str(tiny_explore), "--out", str(kept), "--overwrite", "--steps", "2"]) == 2
    assert {f.name: f.read_bytes() for f in kept.iterdir() if f.is_file()} == before
    (tmp_path / "a-file").write_text("x")
    assert main(["train", "policy", "--data", str(tiny_demos), "--out", str(tmp_path / "a-file"), "--steps", "2"]) == 2
    assert "is a file; --out names a run folder" in capsys.readouterr().err


def test_resume_refuses_other_data_or_settings(tiny_demos, tiny_push, tmp_path, capsys):
    out = tmp_path / "bc"
    args = ["train", "policy", "--out", str(out), "--eval-every", "5", "--batch-size", "8", "--steps", "5"]
    assert main(args + ["--data", str(tiny_demos)]) == 0
    before = (out / "last.safetensors").read_bytes()
    assert main(args + ["--data", str(tiny_push), "--steps", "10", "--resume"]) == 2
    assert main(args + ["--data", str(tiny_demos), "--lr", "0.01", "--steps", "10", "--resume"]) == 2
    err = capsys.readouterr().err
    assert "--resume would mix them: data (" in err and "lr (0.0003 -> 0.01)" in err
    # a run from before a field existed ran with its default: still refused
    cfg = json.loads((out / "config.json").read_text())
    del cfg["train"]["lr"]
    (out / "config.json").write_text(json.dumps(cfg))
    assert main(args + ["--data", str(tiny_demos), "--lr", "0.01", "--steps", "10", "--resume"]) == 2
    assert "lr (0.0003 -> 0.01)" in capsys.readouterr().err
    assert (out / "last.safetensors").read_bytes() == before  # nothing was trained


@pytest.mark.parametrize("precision", ["bf16", "fp32"])
def test_training_precision_is_applied_and_recorded(tiny_demos, tmp_path, precision):
    out = tmp_path / precision
    assert main(["train", "policy", "--data", str(tiny_demos), "--out", str(out), "--steps", "4", "--eval-every", "2",
                 "--batch-size", "8", "--precision", precision]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["precision"] == precision and np.isfinite(m["best_valid"])


def test_auto_precision_follows_the_cpu(monkeypatch, tmp_path):
    from b2m.train import common

    for flags, want in (("flags : fpu avx512f amx_bf16 amx_tile", "bf16"), ("flags : fpu avx2", "fp32")):
        cpuinfo = tmp_path / f"cpuinfo-{want}"
        cpuinfo.write_text(flags + "\n")
        monkeypatch.setattr(common, "CPUINFO", cpuinfo)
        assert common.resolve_precision("auto") == want
    assert common.resolve_precision("fp32") == "fp32"
    with pytest.raises(ValueError, match="--precision must be one of auto, bf16, fp32"):
        from b2m.config import TrainPolicyConfig
        TrainPolicyConfig(precision="fp16")


def test_encoder_diagnostics_separate_the_start_offset(runs, tiny_demos):
    from b2m.data import open_dataset
    from b2m.data.arrays import FlatEpisodes
    from b2m.train.diagnostics import measure
    from b2m.train.encoder import load_encoder

    encoder = load_encoder(runs[0])
    with open_dataset(tiny_demos) as ds:
        eps = FlatEpisodes.load(ds, ds.episodes)
    before, z = measure(encoder, eps)
    with torch.no_grad():
        encoder.head[-1].bias += torch.tensor([0.05, 0.0, 0.0])  # every latent 5 cm along x
    after, z2 = measure(encoder, eps)
    np.testing.assert_allclose(z2, z + [0.05, 0.0, 0.0], atol=1e-6)
    # the offset moves where the first images land and the plain latent error, not the error from the start
    assert after["latent_error_from_start_cm_median"] == pytest.approx(before["latent_error_from_start_cm_median"], abs=1e-3)
    assert after["residual_fraction"] == pytest.approx(before["residual_fraction"], abs=1e-5)
    assert after["start_error_cm_median"] == pytest.approx(
        float(np.median(np.linalg.norm(z[eps.starts] + [0.05, 0.0, 0.0], axis=1)) * 100), abs=1e-3)
    assert after["latent_error_cm_median"] != pytest.approx(before["latent_error_cm_median"], abs=1e-2)


def test_dead_channels_counts_the_channels_that_never_fire(runs, tiny_demos):
    from b2m.data import open_dataset
    from b2m.data.arrays import FlatEpisodes
    from b2m.train.diagnostics import activation_stats, dead_channels, measure
    from b2m.train.encoder import load_encoder

    encoder = load_encoder(runs[0])
    with open_dataset(tiny_demos) as ds:
        eps = FlatEpisodes.load(ds, ds.episodes)
    last = [m for m in encoder.trunk if isinstance(m, torch.nn.Conv2d)][-1]
    with torch.no_grad():  # the last conv layer outputs its bias alone: 3 channels below zero, the rest above
        last.weight.zero_()
        last.bias.copy_(torch.tensor([-1.0] * 3 + [1.0] * (last.out_channels - 3)))
    dead = dead_channels(encoder, eps)
    assert len(dead) == 6 and dead[4] == 3
    # its output is 0 in 3 of C channels and 1 in the rest, at every position of every image
    on = (last.out_channels - 3) / last.out_channels
    assert activation_stats(encoder, eps)["std"][4] == pytest.approx((on * (1 - on)) ** 0.5, rel=1e-6)
    m, _ = measure(encoder, eps)
    assert m["dead_channels"] == dead and m["channels"][4] == last.out_channels


def test_o0_gain_is_zero_for_a_density_blind_to_o0(runs, tiny_demos, tmp_path):
    from b2m.data import open_dataset
    from b2m.data.arrays import FlatEpisodes
    from b2m.models.checkpoint import load_model
    from b2m.train.density import log_rho, o0_gain, run_o0_gain
    from b2m.train.encoder import encode_all, load_encoder

    encoder, (net, _) = load_encoder(runs[0]), load_model(runs[2], "density")
    with open_dataset(tiny_demos) as ds:
        train, valid = FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid)
    z = encode_all(encoder, valid)
    m = json.loads((runs[2] / "metrics.json").read_text())["o0"]  # written by training, on the kept model
    assert m == o0_gain(net, valid, z, train) and 1 <= m["o0_images"] <= 8
    # a run trained before training wrote it is measured on its data instead
    old = shutil.copytree(runs[2], tmp_path / "old")
    metrics = json.loads((old / "metrics.json").read_text())
    del metrics["o0"]
    (old / "metrics.json").write_text(json.dumps(metrics))
    assert run_o0_gain(old, runs[0], tiny_demos) == m
    own = log_rho(net, valid, z)
    fc1 = net.fc1
    with torch.no_grad():  # the trunk's features no longer reach the mixture: every o_0 gives the same density
        fc1.weight.zero_()
    blind = o0_gain(net, valid, z, train)
    assert blind["o0_gain_nats_median"] == 0.0 and blind["swapped_lower"] == 0.0
    assert not np.allclose(own, log_rho(net, valid, z))  # the zeroing changed the density: the 0 is not a no-op


def test_eps_tail_names_the_episode_that_sets_eps(monkeypatch):
    from b2m.data.arrays import FlatEpisodes
    from b2m.train import density
    from b2m.train.density import describe, eps_tail
    lengths = np.array([50, 50, 50, 50])
    valid = FlatEpisodes(names=[f"demo_{k}" for k in range(4)], images=torch.zeros(0), gripper=torch.zeros(0),
                         actions=torch.full((200, 4), 0.01), ee_pos=np.zeros((200, 3)),
                         starts=np.array([0, 50, 100, 150]), lengths=lengths)
    calib = {"quantile": 0.02, "eta": 0.02}
    spread = np.full(200, 5.0)
    spread[[3, 60, 120, 170]] = [0.0, 0.1, 0.2, 0.3]  # one low step in each episode
    eps = float(np.quantile(spread, 0.05))
    calib.update(eps_log=eps, tail=eps_tail(spread, valid, eps))
    assert calib["tail"]["steps_below"] == 4 and calib["tail"]["episodes_below"] == 4
    assert "warning" not in describe(calib)
    one = np.full(200, 5.0)
    one[100:106] = -3.0 - 0.1 * np.arange(6)  # an episode the density models badly: all of the tail is its
    eps = float(np.quantile(one, 0.02))
    calib.update(eps_log=eps, tail=eps_tail(one, valid, eps))
    assert calib["tail"] == {"steps_below": 4, "episodes_below": 1, "top_episode": "demo_2", "top_steps": 4,
                             "top_share": 1.0, "held_out_episodes": 4}
    assert "warning: one held-out episode, demo_2, holds 4 of the 4" in describe(calib)
    # `b2m calibrate density --trim-episodes 1` leaves that episode out and takes the quantile over the others
    lr = 5.0 + np.random.default_rng(0).normal(size=200)
    lr[100:106] = -3.0 - 0.1 * np.arange(6)
    monkeypatch.setattr(density, "log_rho", lambda net, eps, z: lr)
    trimmed = density.calibrate(None, valid, None, valid, 0.02, trim_episodes=1)
    assert trimmed["left_out"] == ["demo_2"] and trimmed["trim_episodes"] == 1
    assert trimmed["eps_log"] == pytest.approx(np.quantile(np.delete(lr, np.s_[100:150]), 0.02))
    assert trimmed["eps_log"] > density.calibrate(None, valid, None, valid, 0.02)["eps_log"] > -4
    assert trimmed["tail"]["top_episode"] != "demo_2" and "trim_episodes" not in density.calibrate(None, valid, None, valid, 0.02)
    with pytest.raises(ValueError, match=r"--trim-episodes must be in \[0, 3\] \(held-out episodes in this data: 4\)"):
        density.calibrate(None, valid, None, valid, 0.02, trim_episodes=4)


def test_density_config_errors():
    from b2m.config import TrainDensityConfig

    for kwargs, msg in (({"warmup_steps": 4000}, r"--warmup-steps must be in \[0, --steps\)"),
                        ({"warmup_steps": -1}, r"--warmup-steps must be in \[0, --steps\)"),
                        ({"steps_per_episode": 0}, r"--steps-per-episode must be in \[1, --batch-size\]"),
                        ({"hidden": 0}, r"--hidden must be >= 1 \(the paper's and the default: 16\), got 0")):
        with pytest.raises(ValueError, match=msg):
            TrainDensityConfig(**kwargs)


def test_cosine_lr_warms_up_linearly():
    from b2m.train.common import cosine_lr

    assert cosine_lr(1e-3, 1, 100) == pytest.approx(cosine_lr(1e-3, 1, 100, warmup=0))
    for step in (1, 5, 10):
        assert cosine_lr(1e-3, step, 100, warmup=10) == pytest.approx(step / 10 * cosine_lr(1e-3, step, 100))
    assert cosine_lr(1e-3, 50, 100, warmup=10) == cosine_lr(1e-3, 50, 100)
    assert cosine_lr(1e-3, 100, 100) == pytest.approx(1e-4)


def test_encoder_config_errors():
    from b2m.config import TrainEncoderConfig

    for kwargs, msg in (({"channels": 0}, "--channels must be >= 1"), ({"max_horizon": 0}, "--max-horizon must be >= 1"),
                        ({"anchor_weight": -1.0}, "--anchor-weight must be >= 0"),
                        ({"augment_shift": -1}, "--augment-shift must be >= 0"),
                        ({"select_on": "last"}, "--select-on must be one of loss, equivariance"),
                        ({"warmup_steps": 3000}, r"--warmup-steps must be in \[0, --steps\)"),
                        ({"warmup_steps": -1}, r"--warmup-steps must be in \[0, --steps\)")):
        with pytest.raises(ValueError, match=msg):
            TrainEncoderConfig(**kwargs)


@pytest.mark.parametrize("select_on", ["equivariance", "loss"])
def test_encoder_keeps_the_checkpoint_its_criterion_picks(runs, tiny_explore, tmp_path, capsys, select_on):
    enc = runs[0]
    args = ["train", "encoder", "--data", str(tiny_explore), "--out", str(tmp_path / "enc"), "--eval-every", "5",
            "--batch-size", "16", "--channels", "16"]
    if select_on != "equivariance":  # the module's encoder was trained with the default, 'equivariance'
        enc = tmp_path / "enc"
        assert main(args + ["--steps", "30", "--select-on", select_on, "--warmup-steps", "10"]) == 0
    train_cfg = json.loads((enc / "config.json").read_text())["train"]
    assert train_cfg["select_on"] == select_on
    assert train_cfg["warmup_steps"] == (10 if select_on == "loss" else 0)
    m, w = json.loads((enc / "metrics.json").read_text()), train_cfg["anchor_weight"]
    crit = [v["equiv"] + (w * v["anchor"] if select_on == "loss" else 0.0) for v in m["valid"]]
    for v, c in zip(m["valid"], crit):
        assert v["metric"] == pytest.approx(c, rel=1e-6)
    assert m["best_step"] == m["valid"][int(np.argmin(crit))]["step"]
    if select_on == "loss":
        # a run from before the field existed picked on its loss: resuming it with the default now is refused
        cfg = json.loads((enc / "config.json").read_text())
        del cfg["train"]["select_on"]
        (enc / "config.json").write_text(json.dumps(cfg))
        assert main(args + ["--steps", "40", "--resume"]) == 2
        assert "select_on ('loss' -> 'equivariance')" in capsys.readouterr().err


def test_shared_shift_moves_both_frames_of_a_pair_alike():
    from b2m.train.common import random_shift

    rng = np.random.default_rng(0)
    frames = torch.rand(3, 3, 16, 16)
    dx, dy = rng.integers(0, 5, 3), rng.integers(0, 5, 3)
    out = random_shift(torch.cat([frames, frames]), 2, rng, (np.tile(dx, 2), np.tile(dy, 2)))  # (6, 3, 16, 16)
    assert torch.equal(out[:3], out[3:]) and out.shape == (6, 3, 16, 16)
    centred = random_shift(frames, 2, rng, (np.full(3, 2), np.full(3, 2)))  # offset = pad: no shift at all
    assert torch.equal(centred, frames)
    shifted = random_shift(frames, 2, rng, (np.zeros(3, int), np.full(3, 2)))  # 2 px to the right
    assert torch.equal(shifted[..., 2:], frames[..., :-2])


@pytest.mark.parametrize("extra", [[], ["--ema-decay", "0.9"]], ids=["plain", "ema"])
def test_resumed_run_equals_uninterrupted(tiny_demos, tmp_path, interrupt_bc, extra):
    base = ["train", "policy", "--data", str(tiny_demos), "--eval-every", "4", "--batch-size", "8", "--steps", "8",
            *extra]
    assert main(base + ["--out", str(tmp_path / "a")]) == 0
    interrupt_bc(6)  # Ctrl-C after the step-4 checkpoint
    assert main(base + ["--out", str(tmp_path / "b")]) == 130
    interrupt_bc(None)
    assert main(base + ["--out", str(tmp_path / "b"), "--resume"]) == 0
    a = (tmp_path / "a" / "last.safetensors").read_bytes()
    b = (tmp_path / "b" / "last.safetensors").read_bytes()
    assert a == b


def test_threshold_overrides_follow_the_documented_rule(runs):
    """Calibrated close and release by default; --gripper-threshold alone is both; both given are both kept."""
    _, bc, _ = runs
    calib = json.loads((bc / "config.json").read_text())["calibration"]
    default = b2m.load_policy(bc)
    assert (default.gripper_threshold, default.release_threshold) == (calib["gripper_threshold"],
                                                                      calib["release_threshold"])
    one = b2m.load_policy(bc, gripper_threshold=0.3)
    assert (one.gripper_threshold, one.release_threshold) == (0.3, 0.3)
    both = b2m.load_policy(bc, gripper_threshold=0.3, release_threshold=0.6)
    assert (both.gripper_threshold, both.release_threshold) == (0.3, 0.6)
    from b2m.recovery.policy import gripper_thresholds  # what `b2m eval` records in its summary
    cfg = json.loads((bc / "config.json").read_text())
    assert gripper_thresholds(cfg) == (default.gripper_threshold, default.release_threshold)
    assert gripper_thresholds(cfg, 0.3) == (0.3, 0.3) and gripper_thresholds(cfg, 0.3, 0.6) == (0.3, 0.6)


def test_recovery_on_any_base_policy_matches_the_augmented_bc(runs):
    """A RecoveryWrapper around BC's own actions gives exactly AugmentedPolicy's actions."""
    enc, bc, den = runs
    aug = b2m.load_policy(bc, encoder=enc, density=den)
    plain = b2m.load_policy(bc)
    wrapped = RecoveryWrapper(lambda obs: plain.act(obs)[0], b2m.load_recovery(enc, den))
    env = make_env("pick-and-drop")
    obs, _ = env.reset(seed=3)
    aug.reset(obs)
    wrapped.reset(obs)
    for _ in range(4):
        a1, i1 = aug.act(obs)
        a2, i2 = wrapped.act(obs)
        np.testing.assert_array_equal(a1, a2)
        assert i1["log_rho"] == i2["log_rho"] and i1["rho_bar"] == i2["rho_bar"]
        obs, *_ = env.step(a1)


class _Scripted:
    """A user's controller: reset/act returning (action, info), gripper always closed."""

    def __init__(self):
        self.resets = 0

    def reset(self, first_obs):
        self.resets += 1

    def act(self, obs):
        return np.array([0.01, 0.0, 0.0, 1.0]), {"mine": True}


def test_recovery_wrapper_keeps_the_base_gripper_and_blends_translation(runs):
    enc, _, den = runs
    rec = b2m.load_recovery(enc, den)
    base = _Scripted()
    agent = RecoveryWrapper(base, rec)
    env = make_env("pick-and-drop")
    obs, _ = env.reset(seed=0)
    agent.reset(obs)
    assert base.resets == 1
    action, info = agent.act(obs)
    assert action.dtype == np.float32 and action[3] == 1.0 and env.action_space.contains(action)
    want = info["rho_bar"] * np.array([0.01, 0, 0]) + (1 - info["rho_bar"]) * info["recovery_action"]
    np.testing.assert_allclose(action[:3], np.clip(want, -0.025, 0.025), rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="expected 4 finite numbers"):
        rec.blend(obs, [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="expected 4 finite numbers"):
        rec.blend(obs, [0.0, np.nan, 0.0, 1.0])
    with pytest.raises(ValueError, match="one frame is expected"):
        agent.act({**obs, "image": np.stack([obs["image"]] * 2)})
    for gripper in (np.array([0.0, 1.0], np.float32), np.array([np.nan], np.float32), 2.0):
        with pytest.raises(ValueError, match="expected one value, 0 \\(open\\) or 1 \\(closed\\)"):
            agent.act({**obs, "gripper": gripper})
    with pytest.raises(TypeError, match="neither callable"):
        RecoveryWrapper(object(), rec)
    with pytest.raises(RuntimeError, match="reset"):
        Recovery(rec.encoder, rec.density, calibration=rec.calibration).assess(obs)


def test_mismatched_runs_are_refused(runs, tiny_demos, capsys):
    enc, bc, den = runs
    with pytest.raises(ValueError, match="both encoder and density"):
        b2m.load_policy(bc, encoder=enc)
    with pytest.raises(ValueError, match="'density' run, but a 'policy' run"):
        b2m.load_policy(den)
    with pytest.raises(ValueError, match="is a 'density' run, but an 'encoder' run"):
        b2m.load_recovery(den, den)
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(bc), "--out", "/tmp/x"]) == 2
    assert "'policy' run, but an 'encoder' run was expected" in capsys.readouterr().err


def test_own_data_written_from_arrays_trains_and_recovers(runs, tiny_demos, tmp_path):
    """The README's path for a user's robot: arrays -> DatasetWriter -> b2m train -> recovery on a callable."""
    from b2m.data import DatasetWriter, open_dataset

    enc = runs[0]
    own = tmp_path / "my-robot.hdf5"
    w = DatasetWriter(own, env_args={"task": "my-robot", "kind": "demos"})
    with open_dataset(tiny_demos) as ds:
        eps = [ds.episode(n) for n in ds.episodes]
    for ep in eps:
        w.add({"obs/image": ep.image, "obs/gripper": ep.gripper, "actions": ep.actions, "rewards": ep.rewards,
               "dones": ep.dones, "states/ee_pos": ep.ee_pos, "states/object_pos": np.zeros_like(ep.ee_pos)},
              attrs={"success": True})
    w.finish(valid_fraction=0.2, seed=0)
    den, bc = tmp_path / "den", tmp_path / "bc"
    assert main(["train", "density", "--data", str(own), "--encoder", str(enc), "--out", str(den),
                 "--steps", "10", "--eval-every", "10", "--batch-size", "16"]) == 0
    assert main(["train", "policy", "--data", str(own), "--out", str(bc), "--steps", "10",
                 "--eval-every", "10", "--batch-size", "16"]) == 0
    assert json.loads((den / "config.json").read_text())["train"]["task"] == "my-robot"
    agent = RecoveryWrapper(lambda obs: np.array([0.0, 0.0, 0.01, 0.0]), b2m.load_recovery(enc, den))
    ep = eps[0]
    agent.reset({"image": ep.image[0], "gripper": ep.gripper[0]})
    for t in (0, len(ep) // 2, len(ep) - 1):
        action, info = agent.act({"image": ep.image[t], "gripper": ep.gripper[t]})
        assert action.shape == (4,) and np.isfinite(action).all() and 0.0 <= info["rho_bar"] <= 1.0
    # the density is measured without an env: no probes (its task is not b2m's), the rest as on b2m's data
    from b2m.evaluate.density_diagnostics import diagnose_density

    d = diagnose_density(den)
    assert d["ood"] is None and "'my-robot' is not one of b2m's" in d["probes_skipped"]
    assert np.isfinite(d["valid_nll"]) and d["o0"]["o0_images"] >= 1 and (den / "log_rho.png").stat().st_size > 0


@pytest.mark.parametrize("persist, hysteresis, release", [(1, 0.0, 1), (3, 0.0, 1), (1, 1.0, 1), (3, 0.0, 3)])
def test_score_matches_online_assessment(runs, tiny_demos, tmp_path, persist, hysteresis, release):
    """`b2m score` (batched, offline) gives each step the log rho and rho_bar that Recovery.assess gives it online."""
    from b2m.data import open_dataset
    from b2m.recovery import GateConfig

    enc, _, den = runs
    out = tmp_path / "score"
    assert main(["score", "--data", str(tiny_demos), "--encoder", str(enc), "--density", str(den),
                 "--out", str(out), "--plot-episodes", "2", "--gate-persist", str(persist),
                 "--gate-hysteresis", str(hysteresis), "--gate-release", str(release)]) == 0
    scores = json.loads((out / "scores.json").read_text())
    assert (out / "log_rho.png").stat().st_size > 0 and scores["gate"]["persist"] == persist
    assert scores["gate"]["hysteresis"] == hysteresis and scores["gate"]["release"] == release
    rec = b2m.load_recovery(enc, den, gate=GateConfig(persist=persist, hysteresis=hysteresis, release=release))
    with open_dataset(tiny_demos) as ds:
        assert scores["episodes"] == len(ds.episodes) and scores["steps"] == ds.num_steps
        ep, row = ds.episode(ds.episodes[1]), scores["per_episode"][1]
    assert row["name"] == ep.name and len(row["log_rho"]) == len(row["rho_bar"]) == len(ep)
    rec.reset({"image": ep.image[0], "gripper": ep.gripper[0]})
    for t in range(len(ep)):  # every step in order: the window, the hysteresis and the release remember earlier steps
        online = rec.assess({"image": ep.image[t], "gripper": ep.gripper[t]})
        assert abs(online["log_rho"] - row["log_rho"][t]) < 1e-3
        assert abs(online["rho_bar"] - row["rho_bar"][t]) < 1e-3
    assert 0.0 <= scores["ood_step_fraction"] <= 1.0


def test_score_refuses_data_of_another_image_size(runs, tmp_path, capsys):
    from b2m.data import DatasetWriter

    enc, _, den = runs
    w = DatasetWriter(tmp_path / "big.hdf5", env_args={"task": "my-robot", "kind": "demos"})
    T = 3
    w.add({"obs/image": np.zeros((T, 96, 96, 3), np.uint8), "obs/gripper": np.zeros((T, 1)), "actions": np.zeros((T, 4)),
           "rewards": np.zeros(T), "dones": np.zeros(T), "states/ee_pos": np.zeros((T, 3)),
           "states/object_pos": np.zeros((T, 3))}, attrs={})
    w.finish(valid_fraction=0.0, seed=0)
    assert main(["score", "--data", str(tmp_path / "big.hdf5"), "--encoder", str(enc), "--density", str(den),
                 "--out", str(tmp_path / "s")]) == 2
    assert "96 px images" in capsys.readouterr().err


def test_off_manifold_probes(runs, tiny_demos, tiny_push):
    from b2m.data import open_dataset
    from b2m.evaluate.offmanifold import ood_auroc, recovery_alone, sample_probe_states

    enc, _, den = runs
    rec = b2m.load_recovery(enc, den)
    with open_dataset(tiny_demos) as ds:
        pairs = sample_probe_states(ds, 12, np.random.default_rng(0))
        for a, b in pairs:
            assert a.seed == b.seed and a.closed == b.closed and a.ever_closed == b.ever_closed
            assert 0.05 - 1e-9 <= np.linalg.norm(b.ee_pos - a.ee_pos) <= 0.15 + 1e-9
            assert np.allclose(b.offset, b.ee_pos - a.ee_pos) and not a.offset.any()
            assert a.ever_closed or not a.closed
        opened = sample_probe_states(ds, 6, np.random.default_rng(0), open_only=True)
        assert len(opened) == 6 and not any(a.closed for a, _ in opened)
        ood = ood_auroc(rec, ds, n=4, open_only=True)
        assert 0.0 <= ood["auroc"] <= 1.0 and ood["pairs"] == 4
        bins = ood["auroc_by_path_distance"]  # the bins partition the displaced states
        assert sum(b["displaced"] for b in bins) == 4 and bins[-1]["path_cm"][1] is None
        assert all(b["auroc"] is None if b["displaced"] == 0 else 0.0 <= b["auroc"] <= 1.0 for b in bins)
        alone = recovery_alone(rec, ds, n=2, steps=3)
        assert 0.0 <= alone["success_rate"] <= 1.0 and alone["starts"] == 2
    with open_dataset(tiny_push) as ds:  # push keeps the gripper closed: there is no open state (this used to hang)
        with pytest.raises(ValueError, match="no held-out step has an open gripper"):
            sample_probe_states(ds, 2, np.random.default_rng(0), open_only=True)


def test_density_ensemble_command(runs, tiny_demos, tiny_push, tmp_path, capsys):
    enc, bc, den = runs
    other, ens = tmp_path / "den-s1", tmp_path / "ens"
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(other),
                 "--steps", "4", "--eval-every", "2", "--batch-size", "16", "--seed", "1"]) == 0
    assert main(["ensemble", "--members", str(den), str(other), "--data", str(tiny_demos), "--encoder", str(enc),
                 "--out", str(ens)]) == 0
    cfg = json.loads((ens / "config.json").read_text())
    assert cfg["kind"] == "density" and cfg["arch"] == "density-ensemble" and cfg["model"]["members"] == 2
    assert np.isfinite(cfg["calibration"]["eps_log"]) and (ens / "metrics.json").stat().st_size > 0
    m = json.loads((ens / "metrics.json").read_text())  # the members' reading of o_0, as their training measured it
    assert m["member_o0_gain_nats_median"] == [json.loads((r / "metrics.json").read_text())["o0"]["o0_gain_nats_median"]
                                              for r in (den, other)] and np.isfinite(m["o0"]["o0_gain_nats_median"])
    # Recalibrated at `b2m ensemble`'s own quantile (the default for an ensemble run), it comes out as written.
    written = (ens / "config.json").read_text()
    assert main(["calibrate", "density", str(ens), "--encoder", str(enc), "--data", str(tiny_demos)]) == 0
    assert json.loads((ens / "config.json").read_text()) == json.loads(written)
    policy = b2m.load_policy(bc, encoder=enc, density=ens)  # an ensemble run is a density run
    env = make_env("pick-and-drop")
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    action, info = policy.act(obs)
    assert env.action_space.contains(action) and np.isfinite(info["log_rho"])
    # --keep: the best members by valid NLL on --data's held-out episodes, best first
    third, best2 = tmp_path / "den-s2", tmp_path / "best2"
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(third),
                 "--steps", "4", "--eval-every", "2", "--batch-size", "16", "--seed", "2"]) == 0
    capsys.readouterr()
    all3 = [den, other, third]
    assert main(["ensemble", "--members", *map(str, all3), "--keep", "2", "--data", str(tiny_demos),
                 "--encoder", str(enc), "--out", str(best2)]) == 0
    assert "keeping 2 of 3 members by valid NLL" in capsys.readouterr().out
    nll = {str(r): json.loads((r / "metrics.json").read_text())["best_valid"] for r in all3}
    kept = json.loads((best2 / "metrics.json").read_text())["members"]
    assert kept == sorted(nll, key=nll.get)[:2]
    assert json.loads((best2 / "config.json").read_text())["model"]["members"] == 2
    with pytest.raises(ValueError, match=r"--keep must be between 2 and the number of --members \(2\), got 3"):
        EnsembleDensityConfig(members=(den, other), keep=3)
    # refusals, each before anything is written
    wide = tmp_path / "den-wide"
    assert main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(wide),
                 "--steps", "2", "--eval-every", "2", "--batch-size", "16", "--n-components", "3"]) == 0
    capsys.readouterr()
    assert main(["ensemble", "--members", str(den), str(wide), "--data", str(tiny_demos), "--encoder", str(enc),
                 "--out", str(tmp_path / "bad")]) == 2
    assert "differ in n_components" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    assert main(["ensemble", "--members", str(den), str(ens), "--data", str(tiny_demos), "--encoder", str(enc),
                 "--out", str(tmp_path / "bad")]) == 2
    assert "already an ensemble" in capsys.readouterr().err
    assert main(["ensemble", "--members", str(den), str(other), "--data", str(tiny_push), "--encoder", str(enc),
                 "--out", str(tmp_path / "bad")]) == 2
    assert "fitted to 'pick-and-drop' demonstrations, but" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    assert main(["ensemble", "--members", str(den), str(other), "--data", str(tiny_demos), "--encoder", str(enc),
                 "--out", str(ens)]) == 2
    assert "exists" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["ensemble", "--members", str(den), "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(tmp_path / "one")])


def test_weight_average_warms_up_and_restores_the_model():
    from b2m.train.common import WeightAverage

    net = torch.nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        net.weight.fill_(0.0)
    ema = WeightAverage(net, decay=0.99)
    with torch.no_grad():
        net.weight.fill_(1.0)
    ema.update(net)  # warm-up decay min(0.99, 2 / 11): the average moves most of the way at once
    assert ema.shadow["weight"].item() == pytest.approx(1 - 2 / 11)
    for _ in range(2000):
        ema.update(net)
    assert ema.shadow["weight"].item() == pytest.approx(1.0, abs=1e-6)
    with torch.no_grad():
        net.weight.fill_(5.0)
    with ema.applied(net):
        assert net.weight.item() == pytest.approx(1.0, abs=1e-6)
    assert net.weight.item() == 5.0


def test_ema_run_saves_the_averaged_weights(tiny_demos, tmp_path):
    from safetensors.torch import load_file

    out = tmp_path / "bc"
    assert main(["train", "policy", "--data", str(tiny_demos), "--out", str(out), "--steps", "6", "--eval-every", "6",
                 "--batch-size", "8", "--ema-decay", "0.9"]) == 0
    saved, last = load_file(str(out / "model.safetensors")), load_file(str(out / "last.safetensors"))
    name = next(k for k in saved if k.endswith("weight"))
    assert torch.equal(saved[name], last[f"ema.{name}"])  # the best (only) checkpoint is the average
    assert not torch.equal(saved[name], last[f"model.{name}"])  # not the raw training weights
    from b2m.config import TrainPolicyConfig

    with pytest.raises(ValueError, match=r"--ema-decay must be in \[0, 1\)"):
        TrainPolicyConfig(ema_decay=1.0)


def test_calibrate_recomputes_thresholds_without_touching_the_weights(runs, tiny_demos, tiny_push, tmp_path, capsys):
    import shutil

    enc, bc0, den0 = runs
    bc, den = tmp_path / "bc", tmp_path / "den"  # copies: the module's runs stay as trained
    shutil.copytree(bc0, bc)
    shutil.copytree(den0, den)
    weights = {r: (r / "model.safetensors").read_bytes() for r in (bc, den)}
    before = {r: json.loads((r / "config.json").read_text()) for r in (bc, den)}
    # At the quantiles it was trained with, a run's calibration comes out as training wrote it.
    assert main(["calibrate", "density", str(den), "--encoder", str(enc), "--data", str(tiny_demos)]) == 0
    assert main(["calibrate", "policy", str(bc), "--data", str(tiny_demos)]) == 0
    for r in (bc, den):
        assert json.loads((r / "config.json").read_text()) == before[r]
    # Another quantile: eps moves with it, and config.json records the quantile that made it.
    assert main(["calibrate", "density", str(den), "--encoder", str(enc), "--data", str(tiny_demos),
                 "--quantile", "0.5"]) == 0
    after = json.loads((den / "config.json").read_text())
    assert after["calibration"]["quantile"] == after["train"]["calibration_quantile"] == 0.5
    assert after["calibration"]["eps_log"] > before[den]["calibration"]["eps_log"]
    assert after["calibration"]["eps_log"] == pytest.approx(after["calibration"]["log_rho_valid_median"])
    capsys.readouterr()  # this data holds one held-out episode, which cannot be left out
    assert main(["calibrate", "density", str(den), "--encoder", str(enc), "--data", str(tiny_demos),
                 "--trim-episodes", "1"]) == 2
    assert "--trim-episodes must be in [0, 0] (held-out episodes in this data: 1)" in capsys.readouterr().err
    assert json.loads((den / "config.json").read_text()) == after
    assert main(["calibrate", "policy", str(bc), "--data", str(tiny_demos), "--gripper-quantile", "0",
                 "--release-quantile", "0"]) == 0
    grip = json.loads((bc / "config.json").read_text())
    assert grip["calibration"]["gripper_threshold"] == grip["calibration"]["release_threshold"] == 0.5  # the authors'
    assert grip["train"]["gripper_quantile"] == 0 and grip["model"] == before[bc]["model"]
    for r in (bc, den):
        assert (r / "model.safetensors").read_bytes() == weights[r]
    # Refusals name the problem and the fix, and leave config.json as it was.
    kept = (den / "config.json").read_text()
    capsys.readouterr()
    assert main(["calibrate", "density", str(den), "--encoder", str(enc), "--data", str(tiny_push)]) == 2
    assert "but" in (err := capsys.readouterr().err) and "pass --data with the dataset it was trained on" in err
    assert main(["calibrate", "density", str(den), "--encoder", str(enc), "--data", str(tmp_path / "none.hdf5")]) == 2
    assert "pass --data" in capsys.readouterr().err
    other = tmp_path / "enc2"
    shutil.copytree(enc, other)
    save_model(other, "encoder", Encoder(EncoderConfig(channels=16)), json.loads((enc / "config.json").read_text())["train"])
    assert main(["calibrate", "density", str(den), "--encoder", str(other), "--data", str(tiny_demos)]) == 2
    assert "another encoder" in capsys.readouterr().err
    assert main(["calibrate", "policy", str(den)]) == 2
    assert "'density' run, but a 'policy' run" in capsys.readouterr().err
    assert (den / "config.json").read_text() == kept


def test_resnet18_bc_loads_local_torchvision_weights_with_imagenet_inputs(tiny_demos, tmp_path, capsys):
    from safetensors.torch import load_file, save_file

    from b2m.models.policy import IMAGENET_MEAN, ResNet18

    # torchvision's names (ours are kept for its weights), with an fc head that must be ignored
    ref = {k: v.contiguous() for k, v in ResNet18().state_dict().items()}
    save_file({**ref, "fc.weight": torch.zeros(1000, 512), "fc.bias": torch.zeros(1000)}, tmp_path / "r18.safetensors")
    policy = b2m.models.policy.BCPolicy(b2m.models.policy.PolicyConfig(backbone="resnet18"))
    policy.backbone.load_torchvision_weights(tmp_path / "r18.safetensors")
    assert all(torch.equal(v, policy.backbone.state_dict()[k]) for k, v in ref.items())
    out = tmp_path / "bc"
    assert main(["train", "policy", "--data", str(tiny_demos), "--out", str(out), "--backbone", "resnet18",
                 "--pretrained", str(tmp_path / "r18.safetensors"), "--steps", "2", "--eval-every", "2",
                 "--batch-size", "4"]) == 0
    buffers = load_file(out / "model.safetensors")
    assert torch.allclose(buffers["img_mean"].flatten(), torch.tensor(IMAGENET_MEAN))
    # a pickle is never opened, and another network's weights are named as such
    (tmp_path / "r18.pth").write_bytes(b"not opened")
    save_file({"conv1.weight": torch.zeros(1)}, tmp_path / "other.safetensors")
    (tmp_path / "cut.safetensors").write_bytes((tmp_path / "r18.safetensors").read_bytes()[:5000])
    for bad, msg in (("r18.pth", "must be a .safetensors file"), ("other.safetensors", "not a torchvision resnet18"),
                     ("cut.safetensors", "not a readable safetensors file")):
        assert main(["train", "policy", "--data", str(tiny_demos), "--out", str(tmp_path / f"bc-{bad}"), "--backbone",
                     "resnet18", "--pretrained", str(tmp_path / bad), "--steps", "2"]) == 2
        assert msg in capsys.readouterr().err
        assert not (tmp_path / f"bc-{bad}").exists()  # refused before a run folder is made


def test_score_says_when_the_data_is_not_the_densitys_task(runs, tiny_demos, tiny_explore, tmp_path, capsys):
    enc, _, den = runs  # a pick-and-drop density
    for data, note in ((tiny_demos, None), (tiny_explore, "holds exploration episodes, but the density models "
                                                          "'pick-and-drop' demonstrations")):
        assert main(["score", "--data", str(data), "--encoder", str(enc), "--density", str(den), "--out",
                     str(tmp_path / "s"), "--plot-episodes", "0"]) == 0
        err = capsys.readouterr().err
        assert (note in err) if note else ("note:" not in err)


def test_diagnose_density_measures_what_training_measured(runs, tiny_demos, tiny_push, tmp_path, capsys):
    enc, bc, den = runs
    out = tmp_path / "diag"
    capsys.readouterr()
    assert main(["diagnose", "density", str(den), "--probes", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "reads o_0:" in printed and "OOD AUROC" in printed and "trunk dead channels" in printed
    d = json.loads((out / "diagnostics.json").read_text())
    metrics, cfg = json.loads((den / "metrics.json").read_text()), json.loads((den / "config.json").read_text())
    # on the data it was trained on, the figures training wrote come back
    assert d["o0"] == metrics["o0"]
    assert d["valid_nll"] == pytest.approx(metrics["best_valid"], abs=1e-4)
    assert d["eps_here"] == pytest.approx(cfg["calibration"]["eps_log"], abs=1e-4)
    assert d["eps_tail_here"]["steps_below"] == cfg["calibration"]["tail"]["steps_below"]
    (t,) = d["trunk"]
    assert len(t["dead"]) == len(t["channels"]) == 6 and t["channels"][-1] == cfg["model"]["hidden"]
    assert all(0 <= k <= c for k, c in zip(t["dead"], t["channels"])) and t["fc1_std_over_o0"] >= 0
    assert d["ood"]["pairs"] == 4 and 0 <= d["ood"]["auroc"] <= 1 and d["recovery_alone"]["starts"] == 2
    for name in ("diagnostics.json", "log_rho.png", "density_slice.png"):
        assert (out / name).stat().st_size > 0, name
    # --probes 0: no env, and it says so; an ensemble reports each member's trunk
    ens, twin = tmp_path / "ens", shutil.copytree(den, tmp_path / "twin")
    assert main(["ensemble", "--members", str(den), str(twin), "--data", str(tiny_demos), "--encoder", str(enc),
                 "--out", str(ens)]) == 0
    capsys.readouterr()
    assert main(["diagnose", "density", str(ens), "--probes", "0", "--data", str(tiny_demos)]) == 0
    assert "env probes skipped: --probes 0" in capsys.readouterr().out
    e = json.loads((ens / "diagnostics.json").read_text())
    assert e["ood"] is None and len(e["trunk"]) == 2 and e["trunk"][0] == e["trunk"][1] == t
    # refusals: another task's data, a run of another kind, a negative probe count
    assert main(["diagnose", "density", str(den), "--data", str(tiny_push), "--out", str(tmp_path / "bad")]) == 2
    assert "holds task 'push'" in capsys.readouterr().err and not (tmp_path / "bad").exists()
    assert main(["diagnose", "density", str(bc), "--out", str(tmp_path / "bad")]) == 2
    assert "'policy' run, but a 'density' run" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"--probes must be >= 0 \(0: no env probes\), got -1"):
        DiagnoseDensityConfig(run=den, probes=-1)


def test_trunk_stats_count_what_never_fires(runs, tiny_demos):
    from b2m.data import open_dataset
    from b2m.data.arrays import FlatEpisodes
    from b2m.evaluate.density_diagnostics import trunk_stats
    from b2m.models.checkpoint import load_model

    net, _ = load_model(runs[2], "density")
    with open_dataset(tiny_demos) as ds:
        eps = FlatEpisodes.load(ds, ds.episodes)
    o0 = eps.to_float(torch.as_tensor(eps.starts))
    before = trunk_stats(net, o0)
    assert before["first_images"] == len(eps.starts) and before["fc1_std_over_o0"] > 0
    with torch.no_grad():  # the first FC outputs its bias alone: 3 units below zero, whatever the image
        net.fc1.weight.zero_()
        net.fc1.bias.copy_(torch.tensor([-1.0] * 3 + [1.0] * (net.cfg.hidden - 3)))
    after = trunk_stats(net, o0)
    assert after["dead"][-1] == 3 and after["fc1_std_over_o0"] == 0.0  # it no longer sees o_0
    assert after["dead"][:-1] == before["dead"][:-1]  # the convs before it are untouched
    on = (net.cfg.hidden - 3) / net.cfg.hidden
    assert after["std"][-1] == pytest.approx((on * (1 - on)) ** 0.5, rel=1e-6)


def test_a_command_group_lists_its_commands(capsys):
    assert main(["diagnose", "--help"]) == 0
    printed = capsys.readouterr().out
    assert "diagnose encoder" in printed and "diagnose density" in printed and "train policy" not in printed
    assert main(["diagnose", "densty"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'diagnose densty'" in err and "diagnose density" in err
