"""The shared tabletop env: Cartesian gripper control, camera observations, grasping.

Tasks subclass :class:`TabletopEnv` and supply the start state, reward and success test.
Everything a policy sees is a camera image and the gripper bit; ground truth is in
``info`` only, for demonstrators and metrics.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede `import mujoco`: headless rendering
# Mesa's llvmpipe (the CPU rasteriser behind EGL here) spreads each frame over worker threads; at
# 64-128 px the hand-offs cost more than the drawing, and our eval workers already use every core.
# Rasterising in the calling thread halves the render time and gives bit-identical frames.
# Mesa reads this when the first GL context is made; set it yourself to override.
os.environ.setdefault("LP_NUM_THREADS", "0")

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from b2m.envs import scene

MAX_STEP = 0.025  # metres per 0.1 s step, per axis
CONTROL_DT = 0.1  # 10 Hz
ALLOWED_IMAGE_SIZES = (64, 96, 128)
_SUBSTEP_CHUNKS = 4  # the tip target is interpolated in this many chunks per step
_MAX_TRACKING_ERROR = 0.01


class StepNoise:
    """Seeded zero-mean Gaussian noise on the xyz step of actions ([dx, dy, dz, gripper]); the gripper is untouched.

    One draw per call, applied or not, so that the draw of step t depends only on the seed and t: b2m's actuation
    noise (``b2m eval --action-noise``) and noise injection while collecting (``b2m collect demos --inject-noise``).
    """

    def __init__(self, std: float, seed: Any) -> None:
        self.std = std
        self.rng = np.random.default_rng(seed)

    def __call__(self, action: np.ndarray, apply: bool = True) -> np.ndarray:
        noise = self.rng.normal(0.0, self.std, 3)
        if not apply:
            return action
        out = np.array(action, np.float32, copy=True)
        out[:3] += noise
        return out


def object_in_hand(rel: np.ndarray) -> bool:
    """Whether closing now would grasp: ``rel`` is object minus fingertip position (m)."""
    return bool(np.hypot(rel[0], rel[1]) < 0.016 and -0.012 < rel[2] < 0.045)


@dataclass(frozen=True)
class TabletopConfig:
    """Knobs shared by every tabletop task (all are env kwargs)."""

    image_size: int = 64
    """Square camera image side in pixels: one of 64, 96, 128."""
    lag_tau: float = 0.05
    """Time constant (s) of the first-order velocity lag between command and motion; 0 disables it."""
    max_episode_steps: int | None = None
    """Time limit in steps; None uses the task's default."""
    terminate_on_success: bool = True
    """End the episode once the task is solved and the object has settled."""

    def __post_init__(self) -> None:
        if self.image_size not in ALLOWED_IMAGE_SIZES:
            raise ValueError(
                f"image_size must be one of {ALLOWED_IMAGE_SIZES}, got {self.image_size}"
            )
        if self.lag_tau < 0:
            raise ValueError(f"lag_tau must be >= 0 seconds, got {self.lag_tau}")
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {self.max_episode_steps}")


class TabletopEnv(gym.Env):
    """Base class; see the task classes for the full spec."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    task_name: str = "tabletop"
    default_max_steps: int = 100
    gripper_forced_closed: bool = False

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self.cfg = TabletopConfig(**kwargs)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.max_steps = self.cfg.max_episode_steps or self.default_max_steps
        s = self.cfg.image_size
        self.model = mujoco.MjModel.from_xml_string(scene.scene_xml(s))
        self.data = mujoco.MjData(self.model)
        self._n_substeps = round(CONTROL_DT / self.model.opt.timestep)
        self._renderer: mujoco.Renderer | None = None
        m = self.model
        self._tip = m.site("tip").id
        self._obj_body = m.body("object").id
        self._obj_qadr = m.jnt_qposadr[m.joint("object").id]
        self._obj_vadr = m.jnt_dofadr[m.joint("object").id]
        self._grip_qadr = [m.jnt_qposadr[m.joint(n).id] for n in ("gx", "gy", "gz")]
        self._finger_qadr = [m.jnt_qposadr[m.joint(n).id] for n in ("finger_l", "finger_r")]
        self._grip_body = m.body("gripper").id
        self._weld = m.equality("grasp").id
        self.observation_space = gym.spaces.Dict(
            image=gym.spaces.Box(0, 255, (s, s, 3), np.uint8),
            gripper=gym.spaces.Box(0.0, 1.0, (1,), np.float32),
        )
        self.action_space = gym.spaces.Box(
            low=np.array([-MAX_STEP] * 3 + [0.0], np.float32),
            high=np.array([MAX_STEP] * 3 + [1.0], np.float32),
            dtype=np.float32,
        )
        self._alpha = 1.0 if self.cfg.lag_tau == 0 else 1.0 - np.exp(-CONTROL_DT / self.cfg.lag_tau)

    # ----------------------------------------------------------------- task hooks
    def _sample_object_xy(self) -> np.ndarray:
        """Uniform over the start region: the half of the table away from the bin."""
        return np.array([self.np_random.uniform(*scene.OBJECT_X_RANGE), self.np_random.uniform(*scene.OBJECT_Y_RANGE)])

    def _task_info(self) -> dict[str, Any]:
        raise NotImplementedError

    @property
    def target_pos(self) -> np.ndarray:
        raise NotImplementedError

    # ----------------------------------------------------------------- state access
    @property
    def ee_pos(self) -> np.ndarray:
        return self.data.site_xpos[self._tip].copy()

    @property
    def object_pos(self) -> np.ndarray:
        return self.data.xpos[self._obj_body].copy()

    @property
    def object_speed(self) -> float:
        return float(np.linalg.norm(self.data.qvel[self._obj_vadr : self._obj_vadr + 3]))

    def teleport(self, ee_pos: np.ndarray, object_pos: np.ndarray | None = None, closed: bool | None = None) -> None:
        """Put the tip at ``ee_pos`` (clipped to the workspace), at rest; optionally move the object and set the gripper.

        For building off-distribution states in benchmarks and tests, never for policies. With
        ``closed=True`` and the object between the fingers, the object is grasped.
        """
        pos = np.clip(np.asarray(ee_pos, float), scene.WORKSPACE_LOW, scene.WORKSPACE_HIGH)
        d = self.data
        d.eq_active[self._weld] = 0
        self._grasped = False
        d.qpos[self._grip_qadr] = pos
        if object_pos is not None:
            d.qpos[self._obj_qadr : self._obj_qadr + 3] = object_pos
            d.qpos[self._obj_qadr + 3 : self._obj_qadr + 7] = [1, 0, 0, 0]
        d.qvel[:] = 0.0
        d.ctrl[:3] = pos
        self._target = pos.copy()
        self._vel[:] = 0.0
        if closed is not None and not self.gripper_forced_closed:
            self._closed = bool(closed)
            finger = 0.0 if closed else scene.FINGER_OPEN
            d.qpos[self._finger_qadr] = finger
            d.ctrl[3:5] = finger
        mujoco.mj_forward(self.model, d)
        if self._closed and not self.gripper_forced_closed and self._object_in_hand():
            self._steps_since_close = 0
            self._update_grasp()
        self._place_shadow()

    def observe(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The current observation and info, e.g. after :meth:`teleport`."""
        return self._obs(), self._info()

    def set_gripper_pos(self, pos: np.ndarray) -> None:
        """Teleport the tip only; see :meth:`teleport`."""
        self.teleport(pos)

    # ----------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        d = self.data
        xy = self._sample_object_xy()
        d.qpos[self._obj_qadr : self._obj_qadr + 3] = [xy[0], xy[1], scene.OBJECT_HALF_HEIGHT]
        d.qpos[self._obj_qadr + 3 : self._obj_qadr + 7] = [1, 0, 0, 0]
        d.qpos[self._grip_qadr] = scene.HOME_POS
        self._target = scene.HOME_POS.copy()
        self._vel = np.zeros(3)
        self._closed = bool(self.gripper_forced_closed)
        finger = 0.0 if self._closed else scene.FINGER_OPEN
        d.qpos[self._finger_qadr] = finger
        d.ctrl[:] = [*scene.HOME_POS, finger, finger]
        d.eq_active[self._weld] = 0
        self._grasped = False
        self._steps_since_close = 99
        self._ever_lifted = False
        self._t = 0
        mujoco.mj_forward(self.model, self.data)
        self._place_shadow()
        return self._obs(), self._info()

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 4 finite floats [dx, dy, dz, gripper], got {action!r}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        self._set_gripper(a[3] >= 0.5)
        # First-order lag: the executed displacement relaxes toward the command.
        self._vel += self._alpha * (a[:3] - self._vel)
        # A blocked arm does not wind up: the set-point stays within 1 cm of the real tip.
        start = np.clip(self._target, self.ee_pos - _MAX_TRACKING_ERROR, self.ee_pos + _MAX_TRACKING_ERROR)
        self._target = np.clip(start + self._vel, scene.WORKSPACE_LOW, scene.WORKSPACE_HIGH)
        self._vel = self._target - start  # hitting a workspace wall stops motion into it
        n = self._n_substeps // _SUBSTEP_CHUNKS
        for k in range(1, _SUBSTEP_CHUNKS + 1):
            self.data.ctrl[:3] = start + (self._target - start) * (k / _SUBSTEP_CHUNKS)
            mujoco.mj_step(self.model, self.data, nstep=n)
        self._update_grasp()
        self._place_shadow()
        self._t += 1
        info = self._info()
        settled = self.object_speed < 0.02
        terminated = bool(self.cfg.terminate_on_success and info["success"] and settled)
        truncated = self._t >= self.max_steps and not terminated
        return self._obs(), float(info["success"]), terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._render()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----------------------------------------------------------------- internals
    def _render(self) -> np.ndarray:
        if self._renderer is None:
            s = self.cfg.image_size
            self._renderer = mujoco.Renderer(self.model, s, s)
        self._renderer.update_scene(self.data, camera="front")
        return self._renderer.render().copy()

    def _place_shadow(self) -> None:
        tip = self.data.site_xpos[self._tip]
        self.data.mocap_pos[0] = [tip[0], tip[1], 0.0008]
        mujoco.mj_kinematics(self.model, self.data)  # move the mocap geom before rendering

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "image": self._render(),
            "gripper": np.array([1.0 if self._closed else 0.0], np.float32),
        }

    def _set_gripper(self, close: bool) -> None:
        if self.gripper_forced_closed:
            close = True
        if close and not self._closed:
            self._steps_since_close = 0
        elif close:
            self._steps_since_close += 1
        if not close and self._grasped:
            self.data.eq_active[self._weld] = 0
            self._grasped = False
        self._closed = close
        finger = 0.0 if close else scene.FINGER_OPEN
        self.data.ctrl[3:5] = finger

    def _object_in_hand(self) -> bool:
        return object_in_hand(self.object_pos - self.ee_pos)

    def _update_grasp(self) -> None:
        # Contact-only grasps of a cylinder are brittle at this timestep; a weld made at the
        # moment the fingers close on the object stands in for a firm grip.
        if (
            self._closed
            and not self._grasped
            and not self.gripper_forced_closed
            and self._steps_since_close <= 1
            and self._object_in_hand()
        ):
            m, d = self.model, self.data
            gp, gq = d.xpos[self._grip_body], d.xquat[self._grip_body]
            op, oq = d.xpos[self._obj_body], d.xquat[self._obj_body]
            inv_gq = np.zeros(4)
            mujoco.mju_negQuat(inv_gq, gq)
            rel_p = np.zeros(3)
            mujoco.mju_rotVecQuat(rel_p, op - gp, inv_gq)
            rel_q = np.zeros(4)
            mujoco.mju_mulQuat(rel_q, inv_gq, oq)
            m.eq_data[self._weld, 3:6] = rel_p
            m.eq_data[self._weld, 6:10] = rel_q
            d.eq_active[self._weld] = 1
            self._grasped = True
        # Counted with the gripper closed, weld or not: fingers can also lift the cylinder by friction.
        if self._closed and self.object_pos[2] > scene.OBJECT_HALF_HEIGHT + 0.02:
            self._ever_lifted = True

    def _info(self) -> dict[str, Any]:
        info = {
            "ee_pos": self.ee_pos,
            "object_pos": self.object_pos,
            "target_pos": self.target_pos.copy(),
            "grasped": bool(self._grasped),
            "gripper_closed": bool(self._closed),
            "step": self._t,
        }
        info.update(self._task_info())
        return info
