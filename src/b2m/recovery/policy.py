"""The recovery policy, the gate, and the recovery-augmented BC policy."""

from __future__ import annotations

import hashlib
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from b2m.envs import MAX_STEP
from b2m.models.checkpoint import RunError, load_model, read_run_config
from b2m.models.common import as_image_batch, make_mixture
from b2m.models.density import DensityNet, gripper_context
from b2m.models.encoder import Encoder
from b2m.models.policy import BCPolicy

ACTION_LOW = np.array([-MAX_STEP] * 3 + [0.0], np.float32)
ACTION_HIGH = np.array([MAX_STEP] * 3 + [1.0], np.float32)


@dataclass(frozen=True)
class RecoveryConfig:
    mode: Literal["log-unit", "density"] = "log-unit"
    """'log-unit': eta * g/||g||, g = grad log rho (authors' code). 'density': eta * grad rho (paper's text)."""
    eta: float | None = None
    """Step scale (m). None: the demonstrations' median step length, from the density run's calibration."""

    def __post_init__(self) -> None:
        if self.mode not in ("log-unit", "density"):
            raise ValueError(f"recovery mode must be 'log-unit' or 'density', got {self.mode!r}")
        if self.eta is not None and not self.eta > 0:
            raise ValueError(f"eta must be > 0, got {self.eta}")


@dataclass(frozen=True)
class GateConfig:
    mode: Literal["log", "density"] = "log"
    """'log': sigmoid((log rho - eps) / tau) (authors' code). 'density': sigmoid((rho + eps) / tau) (paper's text)."""
    eps: float | None = None
    """Offset. None: calibrated; 'log' uses the q-quantile of held-out log rho, 'density' minus the q-quantile of rho."""
    tau: float | None = None
    """Temperature. None: 0.5 for 'log' (authors' value); half the calibrated rho quantile for 'density'."""
    blend: Literal["linear", "tangent"] = "linear"
    """'linear': rho_bar * pi + (1 - rho_bar) * pi_R (the paper's). 'tangent': pi minus (1 - rho_bar) times the
    part of pi that descends the density, plus (1 - rho_bar) * pi_R, so that BC and pi_R never cancel."""
    persist: int = 1
    """The gate reads the highest log rho of the episode's last ``persist`` steps, so that recovery acts only on a
    dip that lasts that many steps, one from the episode's first step too (b2m's variant; 3 measured best with the
    linear blend). 1: this step's alone, as in the paper and the authors' code."""
    hysteresis: float = 0.0
    """Nats (log gate only). Once log rho falls below eps, the gate reads eps + hysteresis as its offset until log
    rho climbs back above it, so that recovery hands the arm back well inside the demonstrations instead of at
    their edge (a Schmitt trigger; b2m's variant). 0: no memory, as in the paper and the authors' code."""
    release: int = 1
    """Log gate only. Once the gate's reading has fallen below eps (recovery in charge), it reads the lowest log
    rho of the last ``release`` steps instead, so that a single reading back on the data does not hand the step
    back to BC mid-recovery: BC gets it back once ``release`` readings in a row are at or above eps. With
    ``persist`` this debounces both edges of the hand-over (b2m's variant). 1: no memory, as in the paper."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hysteresis) and self.hysteresis >= 0):
            raise ValueError(f"gate hysteresis must be >= 0 nats, got {self.hysteresis!r}")
        if self.hysteresis > 0 and self.mode != "log":
            raise ValueError("gate hysteresis is in nats of log rho: it needs the log gate (mode 'log')")
        if not (isinstance(self.persist, int) and self.persist >= 1):
            raise ValueError(f"gate persist must be a whole number of steps >= 1, got {self.persist!r}")
        if not (isinstance(self.release, int) and self.release >= 1):
            raise ValueError(f"gate release must be a whole number of steps >= 1, got {self.release!r}")
        if self.release > 1 and self.mode != "log":
            raise ValueError("gate release compares log rho with eps: it needs the log gate (mode 'log')")
        if self.mode not in ("log", "density"):
            raise ValueError(f"gate mode must be 'log' or 'density', got {self.mode!r}")
        if self.blend not in ("linear", "tangent"):
            raise ValueError(f"blend must be 'linear' or 'tangent', got {self.blend!r}")
        if self.tau is not None and not self.tau > 0:
            raise ValueError(f"tau must be > 0, got {self.tau}")


class Gate:
    """rho_bar in (0, 1): how much to trust BC at a latent with log-density ``log_rho``."""

    def __init__(self, cfg: GateConfig, calibration: dict[str, float] | None = None) -> None:
        calib = calibration or {}
        self.mode, self.blend, self.persist, self.hysteresis = cfg.mode, cfg.blend, cfg.persist, cfg.hysteresis
        self.release = cfg.release
        self.memory = max(self.persist, self.release)  # how many of the episode's last log rho the gate reads
        if cfg.mode == "log":
            self.eps = cfg.eps if cfg.eps is not None else _need(calib, "eps_log")
            self.tau = cfg.tau if cfg.tau is not None else 0.5
        else:
            self.eps = cfg.eps if cfg.eps is not None else -_need(calib, "eps_density")
            self.tau = cfg.tau if cfg.tau is not None else 0.5 * _need(calib, "eps_density")

    def windowed(self, recent, recovering: bool = False) -> float:
        """The log rho the gate reads, from this episode's log rho so far, given whether recovery is in charge.

        Not recovering: the highest of the last ``persist``; a NaN (a degenerate step) loses to any finite value,
        and is read only if all are NaN. Before the episode has ``persist`` steps, the missing ones count as on
        the data (+inf), so that a dip in the first steps must last ``persist`` steps too: the start pose is every
        demonstration's, so a dip there is the density's error, not a drift.
        Recovering, with ``release`` > 1: the lowest of the last ``release`` (a NaN counts as off the data).
        """
        recent = np.asarray(recent, float)
        if recovering and self.release > 1:
            last = recent[-self.release:]
            return -math.inf if np.isnan(last).any() else float(last.min())
        recent = recent[-self.persist:]
        return math.inf if len(recent) < self.persist else float(np.fmax.reduce(recent))

    def over_episode(self, log_rho: np.ndarray) -> np.ndarray:
        """rho_bar at every step of one episode's log rho (T,), as ``Recovery.assess`` gives it step by step."""
        lr = np.asarray(log_rho, float)
        out, recovering = [], False
        for t in range(len(lr)):
            rho_bar, recovering = self.step(self.windowed(lr[:t + 1], recovering), recovering)
            out.append(rho_bar)
        return np.array(out)

    def step(self, log_rho: float, recovering: bool) -> tuple[float, bool]:
        """rho_bar at ``log_rho`` and whether the gate is now recovering, given whether it was (``hysteresis``,
        ``release``).

        Without either the state is always False and this is ``self(log_rho)``."""
        if self.hysteresis == 0 and self.release == 1:
            return self(log_rho), False
        offset = self.hysteresis if recovering else 0.0
        recovering = not log_rho >= self.eps + offset  # a NaN keeps it recovering, or starts it
        return self(log_rho, self.hysteresis if recovering else 0.0), recovering

    def __call__(self, log_rho: float, extra_offset: float = 0.0) -> float:
        if not math.isfinite(log_rho):
            return 0.0 if log_rho < 0 or math.isnan(log_rho) else 1.0
        eps = self.eps + extra_offset
        x = (log_rho - eps) / self.tau if self.mode == "log" else (math.exp(min(log_rho, 700.0)) + eps) / self.tau
        return float(1.0 / (1.0 + math.exp(-max(min(x, 700.0), -700.0))))


def _need(calib: dict[str, float], key: str) -> float:
    if key not in calib:
        raise RunError(f"the density run has no calibrated {key!r}; retrain it with `b2m train density`, "
                       "or pass eps (and tau) explicitly")
    return float(calib[key])


class RecoveryPolicy:
    """pi_R(z): a step up the density of the demonstrations' latents."""

    def __init__(self, cfg: RecoveryConfig, calibration: dict[str, float] | None = None) -> None:
        self.mode = cfg.mode
        self.eta = cfg.eta if cfg.eta is not None else _need(calibration or {}, "eta")

    def __call__(self, density: DensityNet, mix, z: torch.Tensor) -> tuple[np.ndarray, float, bool]:
        """z: (3,). Returns (action (3,), log rho, degenerate) where degenerate flags a zero/NaN gradient."""
        z = z.detach().clone().requires_grad_(True)
        lp = density.log_prob(mix, z.unsqueeze(0))[0]
        (g,) = torch.autograd.grad(lp, z)
        g = g.numpy().astype(np.float64)
        log_rho = float(lp.detach())
        norm = float(np.linalg.norm(g))
        if not np.isfinite(g).all() or norm < 1e-12:
            return np.zeros(3), log_rho, True
        if self.mode == "log-unit":
            return self.eta * g / norm, log_rho, False
        step = self.eta * math.exp(log_rho) * g  # grad rho = rho * grad log rho
        if not np.isfinite(step).all():
            return np.zeros(3), log_rho, True
        return step, log_rho, False


def _check_obs(obs: dict[str, Any]) -> None:
    """One env observation: act() and reset() take a single frame, never a batch."""
    expected = "obs must be a dict with 'image' (H, W, 3) uint8 and 'gripper' (1,) float32, as the env returns"
    if not isinstance(obs, dict) or "image" not in obs or "gripper" not in obs:
        raise ValueError(expected)
    if np.ndim(obs["image"]) != 3:
        raise ValueError(f"obs['image'] has shape {np.shape(obs['image'])}: one frame is expected. {expected}")
    g = np.asarray(obs["gripper"], dtype=np.float64).reshape(-1) if np.size(obs["gripper"]) == 1 else None
    if g is None or not 0.0 <= g[0] <= 1.0:
        raise ValueError(f"obs['gripper'] is {obs['gripper']!r}: expected one value, 0 (open) or 1 (closed). {expected}")


class BCAgent:
    """Plain BC behind the same reset/act interface as :class:`AugmentedPolicy`.

    The gripper command is 1 (close) when BC's p(close) reaches the threshold of the
    current gripper state, else 0: ``gripper_threshold`` while open, ``release_threshold``
    (default: the same) while closed.
    """

    def __init__(self, bc: BCPolicy, gripper_threshold: float = 0.5, release_threshold: float | None = None) -> None:
        release_threshold = gripper_threshold if release_threshold is None else release_threshold
        for name, v in (("gripper_threshold", gripper_threshold), ("release_threshold", release_threshold)):
            if not 0.0 < v < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {v}")
        self.bc = bc.eval()
        self.gripper_threshold, self.release_threshold = gripper_threshold, release_threshold

    def reset(self, first_obs: dict[str, Any]) -> None:
        _check_obs(first_obs)

    @torch.no_grad()
    def bc_action(self, x: torch.Tensor, gripper: np.ndarray) -> np.ndarray:
        """BC's action: xyz in metres and the gripper bit, thresholded for the current gripper state."""
        g = torch.as_tensor(np.asarray(gripper, np.float32)).view(1, 1)
        a = self.bc.to_action(self.bc(x, g))[0].numpy()
        a[3] = float(a[3] >= (self.release_threshold if float(g) >= 0.5 else self.gripper_threshold))
        return a

    def act(self, obs: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        _check_obs(obs)
        a = self.bc_action(as_image_batch(obs["image"], self.bc.cfg.image_size), obs["gripper"])
        return np.clip(a, ACTION_LOW, ACTION_HIGH).astype(np.float32), {"bc_action": a}


class Recovery:
    """Density-guided recovery for any base policy: ``blend(obs, base_action)``.

    Holds the encoder E, the conditional density rho(z | o_0, g), pi_R and the gate.
    ``reset(first_obs)`` caches the mixture of o_0 for both gripper states; ``blend``
    replaces the translation of ``base_action`` with
    ``rho_bar * base[:3] + (1 - rho_bar) * pi_R(E(s))`` (``GateConfig.blend`` 'linear', the
    default; 'tangent' is b2m's variant, see :func:`blend_translation`) and keeps its gripper bit.
    The base action is whatever produced ``[dx, dy, dz, gripper]`` (a b2m BC run, your
    own network, a scripted controller): see :class:`RecoveryWrapper`.
    """

    def __init__(self, encoder: Encoder, density: DensityNet, recovery: RecoveryConfig = RecoveryConfig(),
                 gate: GateConfig = GateConfig(), calibration: dict[str, float] | None = None,
                 action_low: np.ndarray = ACTION_LOW, action_high: np.ndarray = ACTION_HIGH) -> None:
        if encoder.cfg.image_size != density.cfg.image_size:
            raise ValueError(f"the encoder expects {encoder.cfg.image_size} px images and the density "
                             f"{density.cfg.image_size} px; train them on data of one image size")
        self.encoder, self.density = encoder.eval(), density.eval()
        self.calibration = dict(calibration or {})
        self.recovery = RecoveryPolicy(recovery, calibration)
        self.gate = Gate(gate, calibration)
        self.action_low = np.asarray(action_low, np.float32).reshape(4)
        self.action_high = np.asarray(action_high, np.float32).reshape(4)
        self._cache: dict[int, tuple[torch.Tensor, ...]] | None = None
        self._mix1: dict[int, Any] = {}
        self._ever_closed = False

    @property
    def image_size(self) -> int:
        return self.encoder.cfg.image_size

    @torch.no_grad()
    def reset(self, first_obs: dict[str, Any], ever_closed: bool = False) -> None:
        """Cache the mixture for o_0 = ``first_obs['image']``, for every gripper context.

        ``ever_closed``: the gripper has already closed in this episode (for probes that start
        mid-episode; only a 3-phase density reads it)."""
        _check_obs(first_obs)
        o0 = as_image_batch(first_obs["image"], self.image_size)
        fmap = self.density.features(o0)
        self._cache = {g: self.density.mixture_params(fmap, torch.tensor([float(g)]))
                       for g in range(self.density.cfg.phases)}
        # act() scores one latent per step: build those mixtures once (0.1-0.2 ms a step otherwise)
        self._mix1 = {g: make_mixture(*p) for g, p in self._cache.items()}
        self._ever_closed = bool(ever_closed)  # for a 3-phase density: has this episode's gripper closed yet?
        self._recent: deque[float] = deque(maxlen=self.gate.memory)  # this episode's last log rho, for the gate
        self._recovering = False  # the gate's state, for its hysteresis and release

    def require_reset(self) -> None:
        if self._cache is None:
            raise RuntimeError("call reset(first_obs) at the start of every episode before act()")

    def mixture(self, gripper: int, batch: int = 1):
        """rho(. | o_0, g) of the last reset, as a MixtureSameFamily over ``batch`` latents.

        ``gripper`` is the density's context: 0 open, 1 closed (and 2 open after a close, for a 3-phase density)."""
        self.require_reset()
        if int(gripper) not in self._cache:
            raise ValueError(f"gripper context {gripper!r}: this density knows {sorted(self._cache)} "
                             "(0 open, 1 closed, 2 open after a close for a 3-phase density)")
        if batch == 1:
            return self._mix1[int(gripper)]
        return make_mixture(*[t.expand(batch, *t.shape[1:]) for t in self._cache[int(gripper)]])

    def assess(self, obs: dict[str, Any], x: torch.Tensor | None = None) -> dict[str, Any]:
        """z = E(s), log rho, rho_bar and pi_R at ``obs``; ``x`` is its image batch if the caller already checked
        ``obs`` and made it (``AugmentedPolicy.act``).

        Call it once per step, in order, after ``reset``: the gate's window (``GateConfig.persist``), its
        hysteresis state (``GateConfig.hysteresis``) and a 3-phase density's "has the gripper closed yet" all
        remember the episode's earlier steps."""
        self.require_reset()
        if x is None:
            _check_obs(obs)
            x = as_image_batch(obs["image"], self.image_size)
        closed = float(np.asarray(obs["gripper"]).reshape(-1)[0]) >= 0.5
        self._ever_closed = self._ever_closed or closed  # assess runs once per step of the episode
        mix = self.mixture(int(gripper_context(closed, self._ever_closed, self.density.cfg.phases)))
        with torch.no_grad():
            z = self.encoder(x)[0]
        rec, log_rho, degenerate = self.recovery(self.density, mix, z)
        self._recent.append(log_rho)
        rho_bar, self._recovering = self.gate.step(self.gate.windowed(self._recent, self._recovering), self._recovering)
        return {"log_rho": log_rho, "rho_bar": rho_bar, "z": z.numpy().copy(),
                "recovery_action": rec, "zero_gradient": degenerate}

    def blend(self, obs: dict[str, Any], base_action, x: torch.Tensor | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """The recovery-augmented action for ``obs`` and the base policy's ``base_action`` (4,)."""
        base = np.asarray(base_action, np.float32)  # the env's dtype; the blend itself is in float64
        if base.shape not in ((4,), (1, 4)) or not np.isfinite(base).all():
            raise ValueError(f"base action is {np.shape(base_action)} {base.dtype} with values {base.tolist()}; "
                             "expected 4 finite numbers [dx, dy, dz, gripper]")
        base = base.reshape(4)
        info = self.assess(obs, x)
        rho_bar = info["rho_bar"]
        a = base.astype(np.float64)
        # base[:3] stays float32 here: rho_bar * base in float32, as the tables' runs computed it
        # (closed-loop rollouts are chaotic, and a 1e-8 change moves single cells by several points)
        a[:3] = blend_translation(self.gate.blend, rho_bar, base[:3], info["recovery_action"])
        a = np.nan_to_num(a, nan=0.0)
        return np.clip(a, self.action_low, self.action_high).astype(np.float32), {**info, "bc_action": base}


def blend_translation(kind: str, rho_bar: float, pi: np.ndarray, rec: np.ndarray) -> np.ndarray:
    """The translation of the augmented action from BC's ``pi`` (3,) and the recovery's ``rec`` (3,)."""
    if kind == "linear":
        return rho_bar * pi + (1.0 - rho_bar) * rec
    # 'tangent': at the density's edge a linear blend of a BC that points outwards and a
    # pi_R that points inwards comes to rest (measured: the main failure after large
    # pushes). Removing only the outward part of pi keeps BC's motion along the edge.
    n = float(np.linalg.norm(rec))
    if n < 1e-12:  # no usable gradient (pi_R = 0): the same as the linear blend
        return rho_bar * pi
    u = rec / n
    return pi - (1.0 - rho_bar) * min(0.0, float(pi @ u)) * u + (1.0 - rho_bar) * rec


class AugmentedPolicy(BCAgent):
    """BC blended with density-guided recovery: a = rho_bar * pi_BC + (1 - rho_bar) * pi_R."""

    def __init__(self, bc: BCPolicy, encoder: Encoder, density: DensityNet, recovery: RecoveryConfig = RecoveryConfig(),
                 gate: GateConfig = GateConfig(), calibration: dict[str, float] | None = None,
                 gripper_threshold: float = 0.5, release_threshold: float | None = None) -> None:
        super().__init__(bc, gripper_threshold, release_threshold)
        sizes = {bc.cfg.image_size, encoder.cfg.image_size, density.cfg.image_size}
        if len(sizes) != 1:
            raise ValueError(f"the policy, encoder and density expect different image sizes {sorted(sizes)}; "
                             "train them on data of one image size")
        self.core = Recovery(encoder, density, recovery, gate, calibration)

    # the pieces, for plots and benchmarks
    encoder = property(lambda self: self.core.encoder)
    density = property(lambda self: self.core.density)
    recovery = property(lambda self: self.core.recovery)
    gate = property(lambda self: self.core.gate)

    def reset(self, first_obs: dict[str, Any]) -> None:
        """Cache the mixture for o_0 = ``first_obs['image']``, for both gripper states."""
        self.core.reset(first_obs)

    def act(self, obs: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        self.core.require_reset()  # before any work
        _check_obs(obs)
        x = as_image_batch(obs["image"], self.bc.cfg.image_size)  # one image batch for BC and E
        return self.core.blend(obs, self.bc_action(x, obs["gripper"]), x)


class RecoveryWrapper:
    """Any policy plus density-guided recovery, behind the ``reset``/``act`` interface of b2m's agents.

    ``base`` is a callable ``obs -> [dx, dy, dz, gripper]`` or an object with ``act(obs)``
    (returning an action, or ``(action, info)``) and optionally ``reset(first_obs)``. Its
    translation is blended with pi_R by the gate; its gripper bit is kept.
    """

    def __init__(self, base: Any, recovery: Recovery) -> None:
        if not (callable(base) or callable(getattr(base, "act", None))):
            raise TypeError(f"base policy {base!r} is neither callable nor has an act(obs) method")
        self.base, self.core = base, recovery

    def reset(self, first_obs: dict[str, Any]) -> None:
        if callable(getattr(self.base, "reset", None)):
            self.base.reset(first_obs)
        self.core.reset(first_obs)

    def act(self, obs: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        out = self.base.act(obs) if callable(getattr(self.base, "act", None)) else self.base(obs)
        return self.core.blend(obs, out[0] if isinstance(out, tuple) else out)


def load_recovery(encoder: str | Path, density: str | Path, recovery: RecoveryConfig = RecoveryConfig(),
                  gate: GateConfig = GateConfig()) -> Recovery:
    """The :class:`Recovery` of an encoder run and a density run trained on its latents."""
    enc, _ = load_model(encoder, "encoder")
    dens, dcfg = load_model(density, "density")
    require_fitted_to(encoder, density, dcfg)
    return Recovery(enc, dens, recovery, gate, dcfg.get("calibration"))  # type: ignore[arg-type]


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def require_fitted_to(encoder: str | Path, density: str | Path, density_cfg: dict[str, Any],
                      digest: str | None = None) -> None:
    """Refuse a density run whose recorded encoder digest is not that of ``encoder`` (``digest``, if computed)."""
    want = density_cfg.get("encoder_digest")
    if want and want != (digest or file_digest(Path(encoder) / "model.safetensors")):
        raise RunError(f"{density}: was fitted to the latents of another encoder than {encoder} "
                       f"(it names {density_cfg.get('encoder_run')}); pass that encoder, or retrain the density")


def gripper_thresholds(policy_cfg: dict[str, Any], gripper_threshold: float | None = None,
                       release_threshold: float | None = None) -> tuple[float, float]:
    """The (close, release) thresholds that :func:`load_policy` gives a policy run with this config.json."""
    calib = policy_cfg.get("calibration", {})
    if gripper_threshold is None:
        gripper_threshold = float(calib.get("gripper_threshold", 0.5))
        if release_threshold is None:
            release_threshold = calib.get("release_threshold")
    return gripper_threshold, float(gripper_threshold if release_threshold is None else release_threshold)


def load_policy(run_dir: str | Path, encoder: str | Path | None = None, density: str | Path | None = None,
                recovery: RecoveryConfig = RecoveryConfig(), gate: GateConfig = GateConfig(),
                gripper_threshold: float | None = None, release_threshold: float | None = None) -> BCAgent:
    """Plain BC from a policy run; with ``encoder`` and ``density`` runs, the augmented policy.

    ``gripper_threshold`` and ``release_threshold`` None take those calibrated when the policy
    was trained (0.5 for runs without a calibration; the close threshold for runs calibrated
    before release thresholds existed, and when only ``gripper_threshold`` is given).
    """
    bc, bcfg = load_model(run_dir, "policy")
    gripper_threshold, release_threshold = gripper_thresholds(bcfg, gripper_threshold, release_threshold)
    if (encoder is None) != (density is None):
        raise ValueError("pass both encoder and density run folders for BC+recovery, or neither for plain BC")
    if encoder is None:
        return BCAgent(bc, gripper_threshold, release_threshold)  # type: ignore[arg-type]
    core = load_recovery(encoder, density, recovery, gate)
    tasks = (bcfg.get("train", {}).get("task"), read_run_config(density, "density").get("train", {}).get("task"))
    if None not in tasks and tasks[0] != tasks[1]:  # the density must model the states of the demonstrations BC copies
        raise RunError(f"{run_dir}: a policy trained on {tasks[0]!r} demonstrations, but {density} is a density "
                       f"of {tasks[1]!r} demonstrations; pass the density trained on the policy's data")
    return AugmentedPolicy(bc, core.encoder, core.density, recovery, gate, core.calibration,  # type: ignore[arg-type]
                           gripper_threshold, release_threshold)
