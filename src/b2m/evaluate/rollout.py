"""Seeded evaluation rollouts under the nominal and perturbed conditions, in worker processes.

Every episode is a pure function of (config, episode index): workers only change how fast
the results come, never what they are. Torch runs single-threaded in every worker, so the
numbers do not depend on the thread count either.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from itertools import repeat
from pathlib import Path
from typing import Any, Callable

import numpy as np
from tqdm import tqdm

from b2m.config import EvalConfig, PerturbationConfig, to_json_dict
from b2m.envs import make_env
from b2m.envs.tabletop import StepNoise

EVAL_SEED_BASE = 1_000_000
# the per-step arrays a captured episode keeps, in dataset layout (b2m.data.dataset.EPISODE_KEYS)
STEP_KEYS = ("obs/image", "obs/gripper", "actions", "rewards", "dones", "states/ee_pos", "states/object_pos")


def eval_seed(seed: int, i: int) -> int:
    return EVAL_SEED_BASE + seed * 100_003 + i


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (95% by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # At k = 0 (k = n) the bound is exactly 0 (1); the float formula misses it by a rounding error.
    return (0.0 if k == 0 else max(0.0, centre - half), 1.0 if k == n else min(1.0, centre + half))


def mcnemar_p(only_a: int, only_b: int) -> float:
    """Exact two-sided McNemar p-value for paired binary outcomes: ``only_a`` episodes only A solved,
    ``only_b`` only B solved (the episodes both or neither solved carry no information on which is better)."""
    if min(only_a, only_b) < 0:
        raise ValueError(f"counts must be >= 0, got {only_a} and {only_b}")
    m = only_a + only_b
    if m == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(m, i) for i in range(min(only_a, only_b) + 1)) / 2 ** m)


def perturbation_action(p: PerturbationConfig, theta: float, t: int, start: int | None = None,
                        gripper: float = 0.0) -> np.ndarray | None:
    """The action that replaces the policy's at step t, or None when the policy is in control.

    ``start``: the step at which the push begins (default ``p.start_step``; with ``trigger='grasp'`` the
    rollout finds it). ``gripper``: the gripper command during the push and the pause when ``p.gripper`` is
    'hold' (the state at the push's start); 'open' commands 0, as the authors.
    """
    start = p.start_step if start is None else start
    if t < start:
        return None
    k = t - start
    g = gripper if p.gripper == "hold" else 0.0
    if k < p.push_steps:
        step = p.magnitude / p.push_steps
        return np.array([step * math.cos(theta), step * math.sin(theta), 0.0, g], np.float32)
    if k < p.push_steps + p.pause_steps:
        return np.array([0.0, 0.0, 0.0, g], np.float32)
    return None


def _make_agent(cfg: EvalConfig):
    """The thing that acts: a policy from run folders, or the scripted demonstrator."""
    if cfg.expert:
        return None
    from b2m.recovery import GateConfig, RecoveryConfig, load_policy

    return load_policy(cfg.policy, encoder=cfg.encoder, density=cfg.density,
                       recovery=RecoveryConfig(mode=cfg.recovery_mode, eta=cfg.eta),
                       gate=GateConfig(mode=cfg.gate_mode, eps=cfg.eps, tau=cfg.tau, blend=cfg.blend,
                                       persist=cfg.gate_persist, hysteresis=cfg.gate_hysteresis,
                                       release=cfg.gate_release),
                       gripper_threshold=cfg.gripper_threshold, release_threshold=cfg.release_threshold)


def run_episode(cfg: EvalConfig, i: int, agent=None, env=None, manifold: np.ndarray | None = None,
                on_step: Callable[..., None] | None = None, capture: bool = False) -> dict[str, Any]:
    """Episode i of ``cfg``. ``on_step(t, info, action, policy_info, forced)`` sees every step before it is taken.

    ``capture`` keeps the steps the policy was in control of (not the push or the pause) in
    dataset layout under ``rec["steps"]``, for :mod:`b2m.evaluate.harvest`.
    """
    from b2m.experts import make_expert

    seed = eval_seed(cfg.seed, i)
    rng = np.random.default_rng([cfg.seed, i, 7])
    # its own stream, drawn at every step: step t's noise is the same whichever policy acts and whatever came before
    noise = StepNoise(cfg.action_noise, [cfg.seed, i, 13]) if cfg.action_noise > 0 else None
    p = cfg.perturbation
    theta = float(rng.uniform(p.theta_low, p.theta_high)) if cfg.condition == "perturbed" else None
    obs, info = env.reset(seed=seed)
    expert = make_expert(cfg.task, seed=seed) if cfg.expert else None
    if expert is not None:
        expert.reset(info)
    else:
        agent.reset(obs)
    record = i < cfg.record
    frames, trace = [], {"rho_bar": [], "dist": [], "perturbed": [], "gripper": []}
    rho_bars: list[float] = []
    t, done, push_disp = 0, False, None
    # the push's first step: known from the start, or (trigger 'grasp') found once the object is first held
    start = p.start_step if theta is not None and p.trigger == "step" else None
    start_ee, held = info["ee_pos"].copy(), 0.0
    steps: dict[str, list] = {k: [] for k in STEP_KEYS}
    while not done:
        if theta is not None and start is None and info.get("grasped"):
            start = t + p.start_step
        if start is not None and t == start:  # where (and with which gripper state) the push begins
            start_ee, held = info["ee_pos"].copy(), float(np.asarray(obs["gripper"]).reshape(-1)[0])
        forced = perturbation_action(p, theta, t, start, held) if start is not None else None
        rho_bar, pinfo = None, {}
        if expert is not None:
            a = expert.act(info)  # the demonstrator also watches during the push, then resumes
        else:
            a, pinfo = agent.act(obs)
            rho_bar = pinfo.get("rho_bar")
        if forced is not None:
            a = forced
        elif rho_bar is not None:
            rho_bars.append(rho_bar)
        if noise is not None:
            a = noise(a, apply=forced is None)  # never on the push or the pause
        if record:
            frames.append(obs["image"])
            trace["rho_bar"].append(rho_bar)
            trace["perturbed"].append(forced is not None)
            trace["gripper"].append(float(np.asarray(obs["gripper"]).reshape(-1)[0]))
            if manifold is not None:
                trace["dist"].append(float(np.linalg.norm(manifold - info["ee_pos"], axis=1).min()))
        if on_step is not None:
            on_step(t, info, a, pinfo, forced is not None)
        keep = capture and forced is None
        if keep:
            for k, v in (("obs/image", obs["image"]), ("obs/gripper", obs["gripper"]), ("actions", a),
                         ("states/ee_pos", info["ee_pos"]), ("states/object_pos", info["object_pos"])):
                steps[k].append(np.array(v, copy=True))
        obs, reward, term, trunc, info = env.step(a)
        if keep:
            steps["rewards"].append(reward)
            steps["dones"].append(term or trunc)
        if start is not None and t == start + p.push_steps - 1:
            push_disp = (info["ee_pos"] - start_ee).tolist()
        t += 1
        done = term or trunc
    rec: dict[str, Any] = {"episode": i, "seed": seed, "length": t, "success": bool(info["success"])}
    if cfg.task == "pick-and-drop":
        rec["grasp_success"] = bool(info["grasp_success"])
        rec["drop_success"] = bool(info["drop_success"])
    if theta is not None:
        rec["theta"] = theta
        rec["push_displacement"] = push_disp
        if p.trigger != "step":
            rec["push_start"] = start  # None: never grasped, so never pushed
    if rho_bars:
        rec["rho_bar_mean"] = float(np.mean(rho_bars))
        rec["rho_bar_min"] = float(np.min(rho_bars))
    if record:
        rec["frames"] = np.stack(frames)
        rec["trace"] = trace
    if capture:
        rec["takeover_step"] = t - len(steps["actions"])
        rec["steps"] = {k: np.stack(v) if v else np.zeros((0,)) for k, v in steps.items()}
    return rec


def score_recorded(recovery, episodes: list[dict[str, Any]]) -> None:
    """Fill the ``rho_bar`` trace of recorded episodes of a policy without a gate (BC), in place.

    Each frame is scored by ``recovery`` (a :class:`b2m.recovery.Recovery`) with the gripper
    state the policy had at it, so that BC's trace can be drawn beside BC+R's.
    """
    for ep in episodes:
        grip = [np.array([g], np.float32) for g in ep["trace"]["gripper"]]
        recovery.reset({"image": ep["frames"][0], "gripper": grip[0]})
        ep["trace"]["rho_bar"] = [recovery.assess({"image": f, "gripper": g})["rho_bar"]
                                  for f, g in zip(ep["frames"], grip)]


# --------------------------------------------------------------- worker processes
def check_task(cfg: EvalConfig) -> None:
    """Refuse a policy or density run trained on another task's demonstrations than ``cfg.task``."""
    from b2m.models.checkpoint import read_run_config

    for run, kind in ((cfg.policy, "policy"), (cfg.density, "density")):
        trained_on = None if run is None else read_run_config(run, kind).get("train", {}).get("task")
        if trained_on not in (None, cfg.task):
            raise ValueError(f"{run}: is a {kind} run trained on {trained_on!r} demonstrations, not {cfg.task!r}; "
                             f"pass --task {trained_on}, or a {kind} run trained on {cfg.task} data")


_W: dict[str, Any] = {}
# EvalConfig fields that say which episodes to run and where to write them, not how the agent
# or the env is built: a worker keeps its agent and env across evaluations that differ only in these.
_EPISODE_FIELDS = ("condition", "episodes", "seed", "out", "workers", "perturbation", "solved_by", "record",
                   "action_noise")
_KEEP_AGENTS = 16  # agents a worker holds at once: every policy of `b2m reproduce` (a BC+R agent is ~2.5 MB)


def _checkpoint_stamp(run: Path | None) -> tuple | None:
    """(size, mtime) of a run's weights: a run retrained in place gets a new agent, not the cached one."""
    if run is None:
        return None
    f = Path(run) / "model.safetensors"
    st = f.stat() if f.exists() else None
    return (str(run), st.st_size if st else None, st.st_mtime_ns if st else None)


def _worker_init(cfg: EvalConfig, manifold, capture: bool = False) -> None:
    """Point ``_W`` at cfg's agent and env, building each only if this process has none for it yet.

    Every episode starts from ``env.reset(seed)`` and ``agent.reset``, so an agent or env that
    ran other episodes before (of this evaluation or an earlier one) acts as a fresh one would.
    """
    import torch

    torch.set_num_threads(1)
    _W["cfg"], _W["manifold"], _W["capture"] = cfg, manifold, capture
    d = to_json_dict(cfg)
    for k in _EPISODE_FIELDS:
        d.pop(k, None)
    key = json.dumps([d, *(_checkpoint_stamp(r) for r in (cfg.policy, cfg.encoder, cfg.density))],
                     sort_keys=True, default=str)
    agents = _W.setdefault("agents", {})
    if key not in agents:
        while len(agents) >= _KEEP_AGENTS:
            agents.pop(next(iter(agents)))  # the oldest
        agents[key] = _make_agent(cfg)
    _W["agent"] = agent = agents[key]
    size = agent.bc.cfg.image_size if agent is not None else 64
    envs = _W.setdefault("envs", {})
    ekey = (cfg.task, size, cfg.max_episode_steps)
    if ekey not in envs:
        envs[ekey] = make_env(cfg.task, image_size=size, max_episode_steps=cfg.max_episode_steps)
    _W["env"] = envs[ekey]


def _worker_run(i: int) -> dict[str, Any]:
    return run_episode(_W["cfg"], i, _W["agent"], _W["env"], _W["manifold"], capture=_W["capture"])


def _pooled(fn: Callable[[int], Any], setup: tuple, i: int) -> Any:
    _worker_init(*setup)
    return fn(i)


class EvalPool:
    """Spawned worker processes that outlive one evaluation: ``b2m reproduce`` runs every cell through one.

    Starting a worker costs ~3 s here (python, torch, mujoco, models, a GL context), most of
    a 20-episode cell. A worker keeps the agents and envs it built (``_worker_init``), so a
    later evaluation of the same policy or task reuses them. Use it as a context manager;
    the processes start at the first :meth:`map`.
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers is {workers}; expected 1 or more")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> "EvalPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def map(self, fn: Callable[[int], Any], setup: tuple, n: int, desc: str) -> list[Any]:
        """``[fn(i) for i in range(n)]`` in the workers, each set up by ``_worker_init(*setup)`` first."""
        if self._pool is None:
            # A ProcessPoolExecutor raises a failing task's error; an mp.Pool would respawn
            # workers whose initializer fails forever.
            ctx = mp.get_context("spawn")  # forking after a GL context exists hangs the child
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx)
        it = self._pool.map(_pooled, repeat(fn), repeat(setup), range(n))
        return list(tqdm(it, total=n, desc=desc, unit="ep"))


def run_episodes(cfg: EvalConfig, manifold: np.ndarray | None = None, capture: bool = False,
                 desc: str | None = None, pool: EvalPool | None = None) -> list[dict[str, Any]]:
    """Episodes 0..cfg.episodes-1 of ``cfg``, sorted; ``capture``: see :func:`run_episode`."""
    desc = desc or f"eval {cfg.task} {cfg.condition} {'expert' if cfg.expert else ('bc+r' if cfg.encoder else 'bc')}"
    out = map_episodes(cfg, _worker_run, manifold, capture, desc, pool)
    return sorted(out, key=lambda r: r["episode"])


def map_episodes(cfg: EvalConfig, fn: Callable[[int], Any], manifold: np.ndarray | None = None,
                 capture: bool = False, desc: str = "episodes", pool: EvalPool | None = None) -> list[Any]:
    """``[fn(i) for i in range(cfg.episodes)]``, in ``cfg.workers`` spawned processes set up by ``_worker_init``.

    ``fn`` must be a module-level function (it is pickled by name) that reads the worker's
    agent and env from ``_W``. With ``pool``, its workers run them (and ``cfg.workers`` is
    not used); otherwise a pool is started for this call alone. The run folders are loaded
    here first, so that a missing or corrupt checkpoint raises its own error at once
    instead of inside every worker.
    """
    n = cfg.episodes
    check_task(cfg)
    if pool is None and cfg.workers == 1:
        _worker_init(cfg, manifold, capture)
        return [fn(i) for i in tqdm(range(n), desc=desc, unit="ep")]
    _make_agent(cfg)
    if pool is not None:
        return pool.map(fn, (cfg, manifold, capture), n, desc)
    with EvalPool(min(cfg.workers, n)) as own:
        return own.map(fn, (cfg, manifold, capture), n, desc)


def summarize(cfg: EvalConfig, records: list[dict[str, Any]], solved: set[int] | None = None) -> dict[str, Any]:
    keys = ["grasp_success", "drop_success"] if cfg.task == "pick-and-drop" else ["success"]
    names = {"grasp_success": "grasp", "drop_success": "drop", "success": "complete"}

    def rates(recs):
        out = {}
        for k in keys:
            s = sum(r[k] for r in recs)
            lo, hi = wilson(s, len(recs))
            out[names[k]] = {"rate": s / max(1, len(recs)), "successes": s, "n": len(recs), "ci95": [lo, hi]}
        return out

    summary: dict[str, Any] = {
        "task": cfg.task, "condition": cfg.condition,
        "method": "expert" if cfg.expert else ("bc+recovery" if cfg.encoder else "bc"),
        "episodes": len(records), "rates": rates(records),
        "mean_length": float(np.mean([r["length"] for r in records])),
    }
    if any("push_start" in r for r in records):  # a triggered push: some episodes may never have been pushed
        summary["pushed_episodes"] = sum(r.get("push_start") is not None for r in records)
    rb = [r["rho_bar_mean"] for r in records if "rho_bar_mean" in r]
    if rb:
        mins = [r["rho_bar_min"] for r in records if "rho_bar_min" in r]
        summary["rho_bar"] = {"mean": float(np.mean(rb)), "median_of_episode_means": float(np.median(rb)),
                              "mean_of_episode_minima": float(np.mean(mins))}
    if solved is not None:
        sub = [r for r in records if r["seed"] in solved]
        summary["rates_on_solved_seeds"] = rates(sub)
        summary["solved_seeds"] = len(sub)
    return summary


def evaluate(cfg: EvalConfig, manifold: np.ndarray | None = None,
             pool: EvalPool | None = None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run the episodes (in ``pool``'s workers, if given), write ``out`` (summary JSON) and ``out.jsonl``."""
    from b2m.models.checkpoint import write_json

    if Path(cfg.out).is_dir():  # found before the episodes run, not after
        raise ValueError(f"{cfg.out}: is a folder; --out names the summary JSON to write (say {Path(cfg.out) / 'eval.json'})")
    solved = None
    if cfg.solved_by is not None:
        if not Path(cfg.solved_by).exists():
            raise FileNotFoundError(f"{cfg.solved_by}: no such eval file; run the nominal BC eval first")
        ref = json.loads(Path(cfg.solved_by).read_text())
        solved = set(ref["solved_seeds_list"])
    t0 = time.perf_counter()
    records = run_episodes(cfg, manifold, pool=pool)
    wall = time.perf_counter() - t0
    summary = summarize(cfg, records, solved)
    summary["wall_s"] = wall
    summary["env_steps_per_s"] = sum(r["length"] for r in records) / wall
    if summary.get("pushed_episodes") == 0:  # e.g. push, whose gripper is closed on nothing: the weld never forms
        print(f"warning: --perturbation.trigger {cfg.perturbation.trigger}: none of the {len(records)} episodes "
              "grasped the object, so none was pushed and this 'perturbed' cell is a nominal one", file=sys.stderr)
    summary["solved_seeds_list"] = [r["seed"] for r in records if r["success"]]
    if cfg.policy is not None:  # the thresholds it ran with, which the BC run's calibration supplies when not given
        from b2m.models.checkpoint import read_run_config
        from b2m.recovery.policy import gripper_thresholds

        close, release = gripper_thresholds(read_run_config(cfg.policy, "policy"), cfg.gripper_threshold,
                                            cfg.release_threshold)
        summary["gripper_thresholds"] = {"close": close, "release": release}
    summary["config"] = to_json_dict(cfg)
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    jsonl = out.with_suffix(".jsonl")
    tmp = jsonl.with_name(f".{jsonl.name}.tmp{os.getpid()}")
    with tmp.open("w") as f:
        for r in records:
            f.write(json.dumps({k: v for k, v in r.items() if k not in ("frames", "trace")}) + "\n")
    os.replace(tmp, jsonl)
    write_json(out, summary)
    return summary, records
