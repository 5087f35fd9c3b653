"""Roll out demonstrators and exploration, and write the episodes to HDF5."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from tqdm import tqdm

from b2m.data.dataset import DatasetWriter
from b2m.envs import TabletopEnv, make_env
from b2m.envs.tabletop import StepNoise
from b2m.experts import Expert, ExploreExpert, make_expert

EPISODE_SEED_STRIDE = 100_003  # episode i of a run with seed s uses env seed s * stride + i


def episode_seed(seed: int, i: int) -> int:
    return seed * EPISODE_SEED_STRIDE + i


def record_episode(env: TabletopEnv, expert: Expert, seed: int,
                   inject_noise: float = 0.0) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Run ``expert`` for one episode; return the arrays in dataset layout and the last info.

    ``inject_noise`` > 0: the env executes each step plus Gaussian noise of that std per axis (seeded by the
    episode), while ``actions`` keeps the step the expert sent, its correction of where the noise took the arm.
    """
    obs, info = env.reset(seed=seed)
    expert.reset(info)
    noise = StepNoise(inject_noise, [seed, 13]) if inject_noise > 0 else None
    rec: dict[str, list] = {k: [] for k in ("obs/image", "obs/gripper", "actions", "rewards", "dones",
                                             "states/ee_pos", "states/object_pos")}
    done = False
    while not done:
        action = expert.act(info)
        rec["obs/image"].append(obs["image"])
        rec["obs/gripper"].append(obs["gripper"])
        rec["states/ee_pos"].append(info["ee_pos"])
        rec["states/object_pos"].append(info["object_pos"])
        obs, reward, terminated, truncated, info = env.step(action if noise is None else noise(action))
        done = terminated or truncated
        rec["actions"].append(action)
        rec["rewards"].append(reward)
        rec["dones"].append(done)
    return {k: np.stack(v) for k, v in rec.items()}, info


def _episode_attrs(task: str, seed: int, info: dict[str, Any]) -> dict[str, Any]:
    attrs: dict[str, Any] = {"seed": seed, "success": bool(info["success"])}
    if task == "pick-and-drop":
        attrs["grasp_success"] = bool(info["grasp_success"])
        attrs["drop_success"] = bool(info["drop_success"])
    return attrs


def _collect(
    out, kind: str, task: str, env_kwargs: dict[str, Any], n_episodes: int, seed: int, make: Callable[[int], Expert],
    overwrite: bool, keep_failures: bool, valid_fraction: float, desc: str, max_attempts: int,
    inject_noise: float = 0.0, via_radius: float = 0.0,
) -> dict[str, Any]:
    env = make_env(task, **env_kwargs)
    env_args = {"task": task, "kind": kind, "env_kwargs": env_kwargs}
    # b2m's options are recorded only when used, so that the paper's datasets stay as they were
    if inject_noise:
        env_args["inject_noise"] = inject_noise
    if via_radius:
        env_args["via_radius"] = via_radius
    writer = DatasetWriter(out, env_args, overwrite=overwrite)
    kept = dropped = attempts = 0
    try:
        with tqdm(total=n_episodes, desc=desc, unit="ep") as bar:
            while kept < n_episodes and attempts < max_attempts:
                s = episode_seed(seed, attempts)
                attempts += 1
                ep, info = record_episode(env, make(s), s, inject_noise)
                if info["success"] or keep_failures:
                    writer.add(ep, _episode_attrs(task, s, info))
                    kept += 1
                    bar.update(1)
                else:
                    dropped += 1
                bar.set_postfix(dropped=dropped)
        if kept < n_episodes:
            raise RuntimeError(
                f"only {kept} of {n_episodes} episodes succeeded in {attempts} attempts; "
                "lower the demonstrator noise or pass --keep-failures"
            )
        path = writer.finish(valid_fraction, seed)
    except BaseException:
        writer.abort()
        raise
    finally:
        env.close()
    return {"path": str(path), "episodes": kept, "dropped_failures": dropped, "attempts": attempts}


def collect_demos(cfg) -> dict[str, Any]:
    """``b2m collect demos``: ``cfg`` is a :class:`b2m.config.CollectDemosConfig`."""
    return _collect(
        cfg.out, "demos", cfg.task, cfg.env_kwargs(), cfg.episodes, cfg.seed,
        lambda s: make_expert(cfg.task, noise=cfg.noise, seed=s, via_radius=cfg.via_radius),
        cfg.overwrite, cfg.keep_failures, cfg.valid_fraction, f"collect {cfg.task}", 3 * cfg.episodes + 10,
        cfg.inject_noise, cfg.via_radius,
    )


def collect_explore(cfg) -> dict[str, Any]:
    """``b2m collect explore``: ``cfg`` is a :class:`b2m.config.CollectExploreConfig`."""
    kwargs = {**cfg.env_kwargs(), "max_episode_steps": cfg.steps_per_episode, "terminate_on_success": False}
    return _collect(
        cfg.out, "explore", "pick-and-drop", kwargs, cfg.episodes, cfg.seed,
        lambda s: ExploreExpert(seed=s, object_prob=cfg.object_prob, carry_prob=cfg.carry_prob),
        cfg.overwrite, True, cfg.valid_fraction, "collect explore", cfg.episodes,
    )
