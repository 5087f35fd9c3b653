import json

import numpy as np
import pytest
import torch
from torch import distributions as D

from b2m.config import POLICY_BACKBONES
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import RunError, load_model, save_model
from b2m.models.common import as_image_batch, make_mixture
from b2m.models.density import DensityConfig, DensityNet
from b2m.models.encoder import Encoder, EncoderConfig, equivariance_loss
from b2m.models.policy import BACKBONES, BCPolicy, PolicyConfig, bc_loss
from b2m.recovery import BCAgent, Gate, GateConfig, RecoveryConfig, RecoveryPolicy
from b2m.train.policy import calibrate_gripper, shifted_pairs


def _images(b=2, s=64):
    return torch.randint(0, 256, (b, s, s, 3), dtype=torch.uint8)


def test_output_shapes():
    x = as_image_batch(_images(), 64)
    assert x.shape == (2, 3, 64, 64)
    assert Encoder(EncoderConfig())(x).shape == (2, 3)
    for backbone in BACKBONES:
        assert BCPolicy(PolicyConfig(backbone=backbone))(x, torch.zeros(2, 1)).shape == (2, 4)
    gmm = BCPolicy(PolicyConfig(action_modes=5))
    raw = gmm(x, torch.zeros(2, 1))
    assert raw.shape == (2, 5 * 7 + 1) and gmm.to_action(raw).shape == (2, 4)
    mix = gmm.xyz_mixture(raw)
    assert mix.batch_shape == (2,) and mix.event_shape == (3,) and mix.mixture_distribution.probs.shape == (2, 5)
    net = DensityNet(DensityConfig())
    mix, recon = net(x, torch.tensor([0.0, 1.0]))
    assert mix.batch_shape == (2,) and mix.event_shape == (3,)
    assert mix.mixture_distribution.probs.shape == (2, 10)
    assert recon.shape == x.shape
    assert net.log_prob(mix, torch.zeros(2, 3)).shape == (2,)
    for size in (96, 128):
        xs = as_image_batch(_images(1, size), size)
        assert Encoder(EncoderConfig(image_size=size))(xs).shape == (1, 3)


def test_backbone_names_agree_with_the_config():
    assert sorted(POLICY_BACKBONES) == sorted(BACKBONES)


def test_heads_stay_fp32_under_bf16_autocast():
    """bf16 training runs the convolutions in bf16, but z, the mixture and the actions come out in fp32."""
    x = as_image_batch(_images(), 64)
    enc, bc, net = Encoder(EncoderConfig()), BCPolicy(PolicyConfig()), DensityNet(DensityConfig())
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert enc.trunk(x).dtype == torch.bfloat16  # autocast is really on
        z = enc(x)
        raw = bc(x, torch.zeros(2, 1))
        mix, _ = net(x, torch.tensor([0.0, 1.0]))
    assert z.dtype == raw.dtype == mix.component_distribution.mean.dtype == torch.float32
    with torch.no_grad():
        assert torch.allclose(z, enc(x), atol=0.05 * float(z.abs().max()) + 1e-4)


def test_one_component_mdn_equals_normal():
    mu, var = torch.tensor([[[0.1, -0.2, 0.3]]]), torch.tensor([[[0.5, 1.5, 0.2]]])
    mix = make_mixture(mu, var, torch.zeros(1, 1))
    z = torch.tensor([[0.3, 0.1, -0.4]])
    ref = D.Independent(D.Normal(mu[0, 0], var[0, 0].sqrt()), 1).log_prob(z[0])
    assert torch.allclose(mix.log_prob(z)[0], ref, atol=1e-6)


def _toy_density(seed=0):
    torch.manual_seed(seed)
    net = DensityNet(DensityConfig(image_size=64, decoder=False)).double()
    x = as_image_batch(_images(1), 64).double()
    mix, _ = net(x, torch.ones(1, dtype=torch.float64))
    return net, mix


def test_gripper_context_tells_approach_from_release():
    from b2m.models.density import gripper_context

    closed = np.array([0, 0, 1, 1, 0, 0, 1, 0], bool)
    ever = np.maximum.accumulate(closed)
    assert gripper_context(closed, ever, 2).tolist() == [0, 0, 1, 1, 0, 0, 1, 0]
    assert gripper_context(closed, ever, 3).tolist() == [0, 0, 1, 1, 2, 2, 1, 2]
    eps = _flat_episodes([4, 4], np.random.default_rng(0))
    eps.gripper[:, 0] = torch.from_numpy(closed.astype(np.float32))
    assert eps.ever_closed().tolist() == [False, False, True, True, False, False, True, True]  # per episode


def test_three_phase_recovery_tracks_the_release():
    from b2m.recovery import Recovery

    torch.manual_seed(0)
    rec = Recovery(Encoder(EncoderConfig(image_size=32)), DensityNet(DensityConfig(image_size=32, phases=3)),
                   RecoveryConfig(eta=0.01), GateConfig(eps=0.0))
    img = _images(1, 32)[0].numpy()
    obs = lambda g: {"image": img, "gripper": np.array([g], np.float32)}  # noqa: E731
    rec.reset(obs(0.0))
    want = {c: float(rec.density.log_prob(rec.mixture(c), rec.encoder.encode(img[None]))[0]) for c in range(3)}
    assert len({round(v, 6) for v in want.values()}) == 3  # three different mixtures
    got = [rec.assess(obs(g))["log_rho"] for g in (0.0, 1.0, 0.0, 1.0)]
    assert got == pytest.approx([want[0], want[1], want[2], want[1]], abs=1e-5)
    rec.reset(obs(0.0))  # a new episode starts before any close again
    assert rec.assess(obs(0.0))["log_rho"] == pytest.approx(want[0], abs=1e-5)
    rec.reset(obs(0.0), ever_closed=True)  # a probe that starts after the release
    assert rec.assess(obs(0.0))["log_rho"] == pytest.approx(want[2], abs=1e-5)
    with pytest.raises(ValueError, match=r"knows \[0, 1, 2\]"):
        rec.mixture(3)
    with pytest.raises(ValueError, match="phases must be 2"):
        DensityConfig(phases=4)


def test_density_ensemble_is_the_mean_of_its_members():
    from b2m.models.density import DensityEnsemble, DensityEnsembleConfig

    torch.manual_seed(0)
    members = [DensityNet(DensityConfig(image_size=32, decoder=False)).double() for _ in range(2)]
    for k, m in enumerate(members):  # different latent normalisers, as two runs would have
        m.set_normalizer(torch.randn(50, 3, dtype=torch.float64) * (0.05 + 0.05 * k) + 0.1 * k)
    ens = DensityEnsemble(DensityEnsembleConfig(image_size=32, decoder=False, members=2)).double()
    for slot, m in zip(ens.members, members):
        slot.load_state_dict(m.state_dict())
    x = as_image_batch(_images(1, 32), 32).double().repeat(4, 1, 1, 1)
    g = torch.tensor([0.0, 1.0, 0.0, 1.0], dtype=torch.float64)
    z = torch.randn(4, 3, dtype=torch.float64) * 0.05
    each = torch.stack([m.log_prob(m(x, g)[0], z) for m in members])  # (2, 4)
    want = torch.logsumexp(each, 0) - np.log(2)
    mix, recon = ens(x, g)
    assert recon is None and torch.allclose(ens.log_prob(mix, z), want, atol=1e-9)


def test_ensemble_warns_of_members_far_below_the_best():
    from b2m.train.density import weak_members

    # the AMD run's pick-and-drop seeds: two never learned to read o_0
    lines = weak_members(["s0", "s1", "s2", "s3"], [-7.186, -5.815, -6.259, -6.890])
    assert [line.split(":")[1].strip() for line in lines] == ["s1", "s2"]
    assert weak_members(["a", "b", "c"], [-7.10, -6.86, -6.86]) == []  # the Intel run's members


def test_autograd_gradient_matches_finite_differences():
    net, mix = _toy_density()
    z = torch.tensor([0.05, -0.02, 0.03], dtype=torch.float64, requires_grad=True)
    lp = net.log_prob(mix, z.unsqueeze(0))[0]
    (g,) = torch.autograd.grad(lp, z)
    h = 1e-6
    fd = torch.zeros(3, dtype=torch.float64)
    with torch.no_grad():
        for k in range(3):
            e = torch.zeros(3, dtype=torch.float64)
            e[k] = h
            fd[k] = (net.log_prob(mix, (z + e).unsqueeze(0)) - net.log_prob(mix, (z - e).unsqueeze(0)))[0] / (2 * h)
    assert torch.allclose(g, fd, rtol=1e-4, atol=1e-6)


class _ToyNet:
    """A DensityNet stand-in: log_prob of a fixed mixture in plain z units."""

    def log_prob(self, mix, z):
        return mix.log_prob(z)


@pytest.mark.parametrize("mode", ["log-unit", "density"])
def test_recovery_step_raises_log_rho(mode):
    mu = torch.tensor([[[0.0, 0.0, 0.0], [0.1, 0.05, 0.0]]])
    var = torch.full((1, 2, 3), 0.02**2)
    mix = make_mixture(mu, var, torch.zeros(1, 2))
    eta = 0.01 if mode == "log-unit" else 1e-8
    rec = RecoveryPolicy(RecoveryConfig(mode=mode, eta=eta))
    z = torch.tensor([0.03, 0.02, 0.01])
    step, lp, degenerate = rec(_ToyNet(), mix, z)
    assert not degenerate
    after = float(mix.log_prob(torch.as_tensor(z.numpy() + step, dtype=torch.float32).unsqueeze(0))[0])
    assert after > lp
    if mode == "log-unit":
        assert np.isclose(np.linalg.norm(step), eta)


def test_zero_gradient_gives_zero_action():
    mix = make_mixture(torch.zeros(1, 1, 3), torch.ones(1, 1, 3), torch.zeros(1, 1))
    step, _, degenerate = RecoveryPolicy(RecoveryConfig(eta=0.01))(_ToyNet(), mix, torch.zeros(3))
    assert degenerate and np.all(step == 0)
    # A NaN latent (a broken frame, say) is flagged the same way; it never raises mid-episode or yields a NaN step.
    step, lp, degenerate = RecoveryPolicy(RecoveryConfig(eta=0.01))(_ToyNet(), mix, torch.full((3,), float("nan")))
    assert degenerate and np.all(step == 0) and np.isnan(lp)


def test_gripper_command_is_thresholded_probability():
    torch.manual_seed(0)
    bc = BCPolicy(PolicyConfig()).eval()
    img = _images(1)
    obs = {"image": img[0].numpy(), "gripper": np.zeros(1, np.float32)}
    p = float(bc.predict(img, torch.zeros(1, 1))[0, 3])
    assert 0 < p < 1
    below, above = BCAgent(bc, gripper_threshold=max(p - 1e-3, 1e-6)), BCAgent(bc, gripper_threshold=min(p + 1e-3, 1 - 1e-6))
    assert below.act(obs)[0][3] == 1.0 and above.act(obs)[0][3] == 0.0
    with pytest.raises(ValueError, match="gripper_threshold"):
        BCAgent(bc, gripper_threshold=1.0)


def test_closed_gripper_uses_the_release_threshold():
    torch.manual_seed(0)
    bc = BCPolicy(PolicyConfig(use_gripper=True)).eval()
    img = _images(1)
    closed = {"image": img[0].numpy(), "gripper": np.ones(1, np.float32)}
    p = float(bc.predict(img, torch.ones(1, 1))[0, 3])
    lo, hi = max(p - 1e-3, 1e-6), min(p + 1e-3, 1 - 1e-6)
    # While closed, only the release threshold matters: the close threshold is the other side of p.
    assert BCAgent(bc, gripper_threshold=hi, release_threshold=lo).act(closed)[0][3] == 1.0
    assert BCAgent(bc, gripper_threshold=lo, release_threshold=hi).act(closed)[0][3] == 0.0
    opened = {"image": img[0].numpy(), "gripper": np.zeros(1, np.float32)}
    q = float(bc.predict(img, torch.zeros(1, 1))[0, 3])
    assert BCAgent(bc, gripper_threshold=max(q - 1e-3, 1e-6), release_threshold=1 - 1e-6).act(opened)[0][3] == 1.0
    with pytest.raises(ValueError, match="release_threshold"):
        BCAgent(bc, release_threshold=0.0)


def test_gripper_calibration_uses_close_moments_and_carrying_frames():
    torch.manual_seed(0)
    bc = BCPolicy(PolicyConfig(use_gripper=True)).eval()
    # 4 episodes of 8 steps: open for 3, close on step 3, closed until the release on step 6.
    g = np.tile([0, 0, 0, 0, 1, 1, 1, 0], 4).astype(np.float32)[:, None]
    a = np.zeros((32, 4), np.float32)
    a[:, 3] = np.tile([0, 0, 0, 1, 1, 1, 0, 0], 4)
    eps = FlatEpisodes(names=list("abcd"), images=_images(32), gripper=torch.from_numpy(g), actions=torch.from_numpy(a),
                       ee_pos=np.zeros((32, 3)), starts=np.arange(0, 32, 8), lengths=np.full(4, 8))
    vi, va = shifted_pairs(eps, 0)
    with torch.no_grad():
        p = bc.to_action(bc(eps.to_float(vi), eps.gripper[vi]))[:, 3].numpy()
    c = calibrate_gripper(bc, eps, vi, va, q=0.25, release_q=0.1)
    carrying = np.concatenate([p[4::8], p[5::8]])  # closed, and the label keeps it closed
    assert c["close_moments"] == 4 and c["carry_frames"] == 8 and c["release_moments"] == 4
    assert np.isclose(c["gripper_threshold"], np.quantile(p[3::8], 0.25), atol=1e-6)
    assert np.isclose(c["release_threshold"], np.quantile(carrying, 0.1), atol=1e-6)
    # the release moments (step 6) set a floor under the carrying frames' quantile
    floor = calibrate_gripper(bc, eps, vi, va, q=0.25, release_q=0.1, open_q=0.9)
    assert np.isclose(floor["release_open_threshold"], np.quantile(p[6::8], 0.9), atol=1e-6)
    assert floor["release_threshold"] == max(floor["release_open_threshold"], c["release_threshold"])
    assert c["release_open_threshold"] == 0.0 and c["release_carry_threshold"] == c["release_threshold"]
    one = calibrate_gripper(bc, eps, vi, va, q=0.25, release_q=0.0)
    assert one["release_threshold"] == one["gripper_threshold"]
    held = FlatEpisodes(**{**eps.__dict__, "gripper": torch.ones(32, 1), "actions": torch.ones(32, 4)})
    never = calibrate_gripper(bc, held, vi, va, q=0.25, release_q=0.1)  # push: held closed, never released
    assert never["release_moments"] == 0 and never["release_threshold"] == never["gripper_threshold"] == 0.5
    assert calibrate_gripper(bc, eps, vi, va, q=0.0, release_q=0.0)["gripper_threshold"] == 0.5


@pytest.mark.parametrize("mode", ["log", "density"])
def test_gate_is_monotone(mode):
    gate = Gate(GateConfig(mode=mode), {"eps_log": 2.0, "eps_density": 5.0})
    vals = [gate(v) for v in np.linspace(-20, 10, 200)]
    assert all(b >= a for a, b in zip(vals, vals[1:]))
    assert 0 <= vals[0] <= vals[-1] <= 1
    assert gate(float("nan")) == 0.0


def test_gate_persist_acts_only_on_dips_that_last():
    calib = {"eps_log": 0.0}
    lr = np.array([5.0, -5.0, 5.0, -5.0, -5.0, -5.0, -5.0, 5.0, float("nan"), float("nan"), float("nan")])
    one, three = Gate(GateConfig(), calib), Gate(GateConfig(persist=3), calib)
    assert np.allclose(one.over_episode(lr), [one(float(v)) for v in lr])  # persist 1: the paper's gate, step by step
    low = three.over_episode(lr) < 0.5
    # a 1-step dip is ignored; a 4-step one counts from its 3rd step until the first high step after it
    assert low.tolist() == [False, False, False, False, False, True, True, False, False, False, True]
    # a dip from the episode's first step must last 3 steps too: the steps before the episode count as on the data
    assert (three.over_episode(np.array([-5.0, -5.0, -5.0, 5.0])) < 0.5).tolist() == [False, False, True, False]
    assert three.over_episode(lr[1:2])[0] > 0.5
    with pytest.raises(ValueError, match="gate persist must be a whole number of steps >= 1"):
        GateConfig(persist=0)


def test_gate_hysteresis_hands_back_only_well_inside():
    calib = {"eps_log": 0.0}
    gate = Gate(GateConfig(hysteresis=1.0), calib)
    lr = np.array([2.0, -0.5, 0.5, 0.9, 1.2, 0.5, -0.1, float("nan"), 3.0])
    rb = gate.over_episode(lr)
    # below eps at step 1; recovering until log rho reaches eps + 1 (step 4); again below eps at step 6; a NaN keeps it
    assert (rb < 0.5).tolist() == [False, True, True, True, False, False, True, True, False]
    assert rb[2] == pytest.approx(gate(0.5, 1.0)) and rb[5] == pytest.approx(gate(0.5))  # same log rho, other state
    plain = Gate(GateConfig(), calib)
    assert np.allclose(plain.over_episode(lr), [plain(float(v)) for v in lr])  # hysteresis 0: no memory
    for kwargs, msg in (({"hysteresis": -1.0}, "hysteresis must be >= 0"),
                        ({"hysteresis": 1.0, "mode": "density"}, "needs the log gate")):
        with pytest.raises(ValueError, match=msg):
            GateConfig(**kwargs)


def test_gate_release_keeps_recovery_through_a_single_reading_on_the_data():
    calib = {"eps_log": 0.0}
    lr = np.array([2.0, -1.0, -1.0, 1.0, -1.0, 1.0, 1.0, 1.0, -1.0])
    plain = Gate(GateConfig(), calib)
    assert (plain.over_episode(lr) < 0.5).tolist() == [False, True, True, False, True, False, False, False, True]
    gate = Gate(GateConfig(release=3), calib)
    # recovering from step 1; the lone reading on the data at step 3 does not end it; three in a row (5-7) do,
    # and the gate then reads that step's log rho alone again, so step 8's dip hands over at once
    rb = gate.over_episode(lr)
    assert (rb < 0.5).tolist() == [False, True, True, True, True, True, True, False, True]
    assert rb[3] == pytest.approx(gate(-1.0))  # it reads the window's lowest log rho while recovering
    both = Gate(GateConfig(persist=2, release=3), calib)
    # persist 2: step 1's dip alone is not enough, step 2's makes two in a row; then release 3 as above
    assert (both.over_episode(lr) < 0.5).tolist() == [False, False, True, True, True, True, True, False, False]
    nan = Gate(GateConfig(release=2), calib).over_episode(np.array([1.0, -1.0, 1.0, float("nan"), 1.0, 1.0]))
    assert (nan < 0.5).tolist() == [False, True, True, True, True, False]  # a NaN in the window counts as off the data
    for kwargs, msg in (({"release": 0}, "release must be a whole number of steps >= 1"),
                        ({"release": 2, "mode": "density"}, "needs the log gate")):
        with pytest.raises(ValueError, match=msg):
            GateConfig(**kwargs)


def test_tangent_blend_never_cancels_and_matches_the_ends():
    from b2m.recovery.policy import blend_translation

    rec = np.array([0.02, 0.0, 0.0])  # pi_R: up the density along +x
    pi = np.array([-0.03, 0.01, 0.0])  # BC: mostly outwards, a little along the edge
    ws = np.linspace(0, 1, 101)
    lin = [np.linalg.norm(blend_translation("linear", w, pi, rec)) for w in ws]
    tan = [blend_translation("tangent", w, pi, rec) for w in ws]
    assert min(lin) < 0.005  # at rho_bar = 0.4 the linear blend keeps only 0.4 of BC's sideways 0.01
    assert min(np.linalg.norm(a) for a in tan) >= 0.01  # the tangent blend keeps BC's motion along the edge
    assert np.allclose(tan[-1], pi) and np.allclose(tan[0], [0.02, 0.01, 0.0])  # rho_bar 1: BC; 0: pi_R + tangent
    assert all(a[0] >= w * pi[0] + (1 - w) * rec[0] - 1e-12 for w, a in zip(ws, tan))  # never less climb than linear
    inwards = np.array([0.01, 0.01, 0.0])  # BC already climbs: nothing of it is removed
    assert np.allclose(blend_translation("tangent", 0.3, inwards, rec), inwards + 0.7 * rec)
    assert np.allclose(blend_translation("tangent", 0.3, pi, np.zeros(3)), 0.3 * pi)  # no gradient: as linear
    with pytest.raises(ValueError, match="blend must be 'linear' or 'tangent'"):
        GateConfig(blend="sum")


def _dot_images(pos: np.ndarray, s: int = 32) -> torch.Tensor:
    """Images of a bright dot at 2-D positions pos (N, 2) in [-1, 1]."""
    yy, xx = np.mgrid[0:s, 0:s] / (s - 1) * 2 - 1
    img = np.exp(-((xx[None] - pos[:, 0, None, None]) ** 2 + (yy[None] - pos[:, 1, None, None]) ** 2) / 0.02)
    return torch.from_numpy(np.repeat(img[..., None], 3, -1)).float()  # (N, s, s, 3)


def test_encoder_learns_equivariance_on_dots():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.7, 0.7, (256, 2))
    a = rng.uniform(-0.15, 0.15, (256, 2))
    q = np.clip(p + a, -0.95, 0.95)
    act = torch.from_numpy(np.c_[q - p, np.zeros(256)]).float()
    x, x2 = as_image_batch(_dot_images(p), 32), as_image_batch(_dot_images(q), 32)
    enc = Encoder(EncoderConfig(image_size=32))
    opt = torch.optim.Adam(enc.parameters(), 1e-3)

    def residual():
        with torch.no_grad():
            return float(equivariance_loss(enc(x), enc(x2), act))

    before = residual()
    g = torch.Generator().manual_seed(0)
    for _ in range(200):  # minibatches of 32 pairs: full-batch steps cost ~8x more for the same result
        i = torch.randperm(len(act), generator=g)[:32]
        loss = equivariance_loss(enc(x[i]), enc(x2[i]), act[i])
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert residual() < 0.25 * before


def test_mixture_head_acts_on_its_most_probable_mode():
    """Not on the mixture's mean: with modes at -1 (weight 0.3) and +2 (0.7) in normalised x, the action is +2's."""
    bc = BCPolicy(PolicyConfig(action_modes=2))
    bc.set_normalizer(torch.tensor([[0.0, 0.0, 0.0], [0.02, 0.02, 0.02]]))  # mean 0.01, std 0.0141
    means = torch.tensor([[-1.0, 0.0, 0.0], [2.0, 0.5, -0.5]])
    var = torch.full((2, 3), 0.0)  # ELU(0) + 1: unit variance
    logits = torch.log(torch.tensor([0.3, 0.7]))
    raw = torch.cat([means.flatten(), var.flatten(), logits, torch.tensor([0.0])]).unsqueeze(0)  # (1, 15)
    a = bc.to_action(raw)[0]
    assert torch.allclose(a[:3], torch.tensor([2.0, 0.5, -0.5]) * bc.act_std + bc.act_mean)
    assert torch.isclose(a[3], torch.tensor(0.5))  # the gripper logit is the last raw output
    mix = bc.xyz_mixture(raw)
    assert torch.allclose(mix.mean[0], 0.3 * means[0] + 0.7 * means[1])  # which the action is not
    bc_mean = BCPolicy(PolicyConfig(action_modes=2, act_on="mean"))
    bc_mean.load_state_dict(bc.state_dict())
    assert torch.allclose(bc_mean.to_action(raw)[0, :3], mix.mean[0] * bc.act_std + bc.act_mean)  # unless asked
    assert torch.allclose(mix.mixture_distribution.probs[0], torch.tensor([0.3, 0.7]))
    with pytest.raises(ValueError, match="action_modes"):
        PolicyConfig(action_modes=0)
    with pytest.raises(ValueError, match="not a mixture"):
        BCPolicy(PolicyConfig()).xyz_mixture(raw)


def test_mixture_head_keeps_both_ways_that_mse_averages():
    """One image, demonstrated going +x half the time and -x the other half: MSE learns to stand still, the
    five-mode head to go one of the two ways, at the demonstrations' speed."""
    torch.manual_seed(0)
    x = as_image_batch(torch.full((64, 16, 16, 3), 128, dtype=torch.uint8), 16)
    step = 0.01 * torch.tensor([1.0, -1.0]).repeat(32)  # (64,)
    actions = torch.stack([step, torch.zeros(64), torch.zeros(64), torch.zeros(64)], 1)
    moved = {}
    for k in (1, 5):
        bc = BCPolicy(PolicyConfig(image_size=16, action_modes=k))
        bc.set_normalizer(actions[:, :3])
        opt = torch.optim.Adam(bc.parameters(), 3e-3)
        for _ in range(150):
            loss, _ = bc_loss(bc, bc(x, torch.zeros(64, 1)), actions, 1.0, 1.0)
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():  # in train mode: batch norm of identical images gives the features training saw
            moved[k] = abs(float(bc.to_action(bc(x, torch.zeros(64, 1)))[0, 0]))
    assert moved[1] < 0.002 and 0.008 < moved[5] < 0.012, moved


def _flat_episodes(lengths, rng):
    n = sum(lengths)
    return FlatEpisodes(names=[f"ep{i}" for i in range(len(lengths))],
                        images=torch.zeros((n, 8, 8, 3), dtype=torch.uint8), gripper=torch.zeros((n, 1)),
                        actions=torch.from_numpy(rng.normal(0, 0.02, (n, 4))).float(), ee_pos=np.zeros((n, 3)),
                        starts=np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths=np.array(lengths))


def test_checkpoint_round_trip(tmp_path):
    """A loaded run gives the saved module's outputs bit for bit, with channels_last weights (the images' layout)."""
    torch.manual_seed(0)
    x = as_image_batch(_images(), 64)
    models = {
        "encoder": ("encoder", Encoder(EncoderConfig())),
        "policy": ("policy", BCPolicy(PolicyConfig())),
        "policy-resnet18": ("policy", BCPolicy(PolicyConfig(backbone="resnet18"))),
        "policy-modes": ("policy", BCPolicy(PolicyConfig(action_modes=3))),
        "density": ("density", DensityNet(DensityConfig())),
    }
    for name, (kind, m) in models.items():
        if kind == "policy":
            m.set_normalizer(torch.randn(10, 3) * 0.01)
        m.eval()
        save_model(tmp_path / name, kind, m, {"seed": 0})
        m2, cfg = load_model(tmp_path / name, kind)
        assert cfg["kind"] == kind
        convs = [p for p in m2.parameters() if p.ndim == 4]
        assert convs and all(p.is_contiguous(memory_format=torch.channels_last) for p in convs)
        with torch.no_grad():
            if kind == "policy":
                assert torch.equal(m(x, torch.ones(2, 1)), m2(x, torch.ones(2, 1)))
            elif kind == "density":
                a, b = m(x, torch.ones(2))[0], m2(x, torch.ones(2))[0]
                z = torch.randn(2, 3)
                assert torch.equal(a.log_prob(z), b.log_prob(z))
            else:
                assert torch.equal(m(x), m2(x))


def test_bad_images_are_refused():
    with pytest.raises(ValueError, match=r"expected \(B, 64, 64, 3\)"):
        as_image_batch(np.zeros((2, 32, 32, 3), np.uint8), 64)
    with pytest.raises(ValueError, match="dtype"):
        as_image_batch(np.zeros((64, 64, 3), np.int32), 64)
    bad = np.zeros((64, 64, 3), np.float32)
    bad[3, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        as_image_batch(bad, 64)
    with pytest.raises(ValueError, match="divide a 0-255 float image by 255"):
        as_image_batch(np.full((64, 64, 3), 200.0, np.float32), 64)


def test_bad_run_folders(tmp_path):
    save_model(tmp_path / "enc", "encoder", Encoder(EncoderConfig()), {})
    with pytest.raises(RunError, match="is an 'encoder' run, but a 'policy' run was expected"):
        load_model(tmp_path / "enc", "policy")
    (tmp_path / "enc" / "model.safetensors").unlink()
    with pytest.raises(RunError, match="model.safetensors is missing"):
        load_model(tmp_path / "enc", "encoder")
    with pytest.raises(RunError, match="no such run folder"):
        load_model(tmp_path / "nothing", "encoder")
    with pytest.raises(RunError, match=r"is a file; pass a run folder \(here: .*enc\)"):  # the weights, for the run
        load_model(tmp_path / "enc" / "config.json", "encoder")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "config.json").write_text("{not json")
    with pytest.raises(RunError, match="not valid JSON"):
        load_model(tmp_path / "junk", "encoder")
    save_model(tmp_path / "trunc", "encoder", Encoder(EncoderConfig()), {})
    w = tmp_path / "trunc" / "model.safetensors"
    w.write_bytes(w.read_bytes()[:100])
    with pytest.raises(RunError, match="cannot be loaded"):
        load_model(tmp_path / "trunc", "encoder")
    # config.json edited by hand: each problem named, not a bare KeyError
    save_model(tmp_path / "edit", "encoder", Encoder(EncoderConfig()), {})
    path = tmp_path / "edit" / "config.json"
    good = json.loads(path.read_text())
    for edit, match in (({"model": None}, 'has no "model" section'),
                        ({"arch": "encoder-v9"}, 'unknown "arch" \'encoder-v9\''),
                        ({"model": {**good["model"], "image_size": "big"}}, "does not describe a buildable encoder")):
        path.write_text(json.dumps({**good, **edit}))
        with pytest.raises(RunError, match=match):
            load_model(tmp_path / "edit", "encoder")
