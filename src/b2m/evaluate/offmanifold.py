"""Off-manifold probes: the density as an OOD detector, and recovery alone (BC off).

Both start from held-out demonstration states, rebuilt in the env: the episode's seed
gives the same object placement and so the same o_0; the gripper is then teleported to the
demonstrated position (in-distribution) or 5-15 cm away from it (displaced).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from b2m.data import Dataset
from b2m.envs import make_env, scene
from b2m.recovery import Recovery


@dataclass(frozen=True)
class ProbeState:
    seed: int  # env seed of the demonstration episode (fixes o_0)
    ee_pos: np.ndarray  # demonstrated tip position
    object_pos: np.ndarray
    closed: bool
    offset: np.ndarray  # displacement applied (zeros for in-distribution)
    path_distance: float = 0.0  # from the tip to the nearest point of its episode's whole demonstrated path (m)
    ever_closed: bool = False  # the gripper closed at this step or before it in the demonstration


def has_open_states(ds: Dataset) -> bool:
    """Whether any held-out step has an open gripper (push demonstrations keep it closed)."""
    return any((ds.episode(name).gripper[:, 0] < 0.5).any() for name in ds.valid)


def sample_probe_states(ds: Dataset, n: int, rng: np.random.Generator, lo: float = 0.05, hi: float = 0.15,
                        open_only: bool = False) -> list[tuple[ProbeState, ProbeState]]:
    """n pairs (demonstrated state, same state displaced by lo..hi metres in a random 3-D direction)."""
    eps = [ds.episode(name) for name in ds.valid]
    if open_only and not has_open_states(ds):
        raise ValueError(f"{ds.path}: no held-out step has an open gripper, so there is no open-gripper state to probe; "
                         "drop open_only (push demonstrations keep the gripper closed)")
    pairs = []
    while len(pairs) < n:
        ep = eps[rng.integers(len(eps))]
        t = int(rng.integers(len(ep)))
        closed = bool(ep.gripper[t, 0] >= 0.5)
        ever = bool((ep.gripper[: t + 1, 0] >= 0.5).any())
        if open_only and closed:
            continue
        ee, obj = ep.ee_pos[t].astype(float), ep.object_pos[t].astype(float)
        for _ in range(100):
            d = rng.normal(size=3)
            d *= rng.uniform(lo, hi) / np.linalg.norm(d)
            target = ee + d
            if np.all(target >= scene.WORKSPACE_LOW) and np.all(target <= scene.WORKSPACE_HIGH):
                break
        else:
            continue
        seed = int(ep.attrs["seed"])
        # A held object moves with the gripper; a resting one stays where it is.
        carried = closed and np.linalg.norm(obj[:2] - ee[:2]) < 0.02 and obj[2] > scene.OBJECT_HALF_HEIGHT + 0.005
        obj_displaced = obj + d if carried else obj
        path = float(np.linalg.norm(ep.ee_pos - target, axis=1).min())
        pairs.append((ProbeState(seed, ee, obj, closed, np.zeros(3), 0.0, ever),
                      ProbeState(seed, target, obj_displaced, closed, d, path, ever)))
    return pairs


def place_probe(env, st: ProbeState):
    """Rebuild a probe state in ``env``: (o_0 of its episode, the observation there, info)."""
    first, _ = env.reset(seed=st.seed)
    env.teleport(st.ee_pos, st.object_pos, closed=st.closed)
    obs, info = env.observe()
    return first, obs, info


def auroc(pos: np.ndarray, neg: np.ndarray) -> float:
    """P(score of an in-distribution state > score of a displaced one), ties counting half."""
    pos, neg = np.asarray(pos, float), np.asarray(neg, float)
    allv = np.concatenate([pos, neg])
    order = allv.argsort(kind="mergesort")
    ranks = np.empty(len(allv))
    ranks[order] = np.arange(1, len(allv) + 1)
    for v in np.unique(allv):  # average ranks of ties
        m = allv == v
        ranks[m] = ranks[m].mean()
    return float((ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg)))


PATH_BINS_CM = ((0.0, 2.0), (2.0, 3.0), (3.0, 5.0), (5.0, None))  # cm from the path; None: no upper end


def auroc_by_path(scores_in, scores_out, path_distance: np.ndarray) -> list[dict[str, Any]]:
    """AUROC of the demonstrated states against the displaced ones in each band of distance from their path.

    Near the path, p(z | o_0, g), which pools every step of the episode, is rightly about as high as
    on the demonstrated step itself, so the separation grows with the distance."""
    out = np.asarray(scores_out, float)
    cm = np.asarray(path_distance, float) * 100
    bands = []
    for lo, hi in PATH_BINS_CM:
        m = (cm >= lo) & (cm < (np.inf if hi is None else hi))
        bands.append({"path_cm": [lo, hi], "displaced": int(m.sum()),
                      "auroc": auroc(scores_in, out[m]) if m.any() else None})
    return bands


def probe_log_rho(recovery: Recovery, ds: Dataset, n: int = 200, seed: int = 0, open_only: bool = False,
                  desc: str | None = None) -> tuple[list[tuple[ProbeState, ProbeState]], np.ndarray, np.ndarray]:
    """log rho of ``n`` demonstrated states and of the same states displaced 5-15 cm: (pairs, in (n,), out (n,)).

    ``desc``: show a progress bar with this label.
    """
    env = make_env(ds.task, **ds.env_kwargs)
    rng = np.random.default_rng(seed)
    scores: dict[str, list[float]] = {"in": [], "out": []}
    pairs = sample_probe_states(ds, n, rng, open_only=open_only)
    for a, b in tqdm(pairs, desc=desc, disable=desc is None, leave=False):
        for key, st in (("in", a), ("out", b)):
            first, obs, _ = place_probe(env, st)
            recovery.reset(first, ever_closed=st.ever_closed)
            scores[key].append(recovery.assess(obs)["log_rho"])
    env.close()
    return pairs, np.asarray(scores["in"], float), np.asarray(scores["out"], float)


def ood_auroc(recovery: Recovery, ds: Dataset, n: int = 200, seed: int = 0, off_path: float = 0.05,
              open_only: bool = False, desc: str | None = None) -> dict[str, Any]:
    """AUROC of log rho, demonstrated states against the same states displaced 5-15 cm.

    Also reported over the displaced states at least ``off_path`` from their episode's whole path.
    ``open_only``: probe open-gripper states only (the kind a perturbation produces).
    """
    pairs, inside, out = probe_log_rho(recovery, ds, n, seed, open_only, desc)
    return summarise_probes(pairs, inside, out, off_path)


def summarise_probes(pairs: list[tuple[ProbeState, ProbeState]], inside: np.ndarray, out: np.ndarray,
                     off_path: float = 0.05) -> dict[str, Any]:
    """:func:`ood_auroc`'s figures from :func:`probe_log_rho`'s scores."""
    # A state displaced off one demonstrated step can land on a later part of the same path,
    # where the density is rightly high; this subset is displaced off the whole path.
    dist = np.array([b.path_distance for _, b in pairs])
    off = dist >= off_path
    return {"auroc": auroc(inside, out), "pairs": len(pairs),
            "auroc_by_path_distance": auroc_by_path(inside, out, dist),
            "log_rho_in_median": float(np.median(inside)), "log_rho_out_median": float(np.median(out)),
            "off_path_m": off_path, "displaced_off_path": int(off.sum()),
            "auroc_off_path": auroc(inside, out[off]) if off.any() else None}


def manifold_points(ds: Dataset) -> np.ndarray:
    return np.concatenate([ds.episode(n).ee_pos for n in ds.episodes])


def recovery_alone(recovery: Recovery, ds: Dataset, n: int = 100, steps: int = 30, radius: float = 0.02,
                   seed: int = 0, open_only: bool = False, desc: str | None = None) -> dict[str, Any]:
    """Follow pi_R alone for ``steps`` steps from displaced states; success = within ``radius`` of the manifold.

    ``desc``: show a progress bar with this label.
    """
    env = make_env(ds.task, **ds.env_kwargs)
    manifold = manifold_points(ds)
    rng = np.random.default_rng(seed)
    d0, d1, flags = [], [], 0
    for _, st in tqdm(sample_probe_states(ds, n, rng, open_only=open_only), desc=desc, disable=desc is None, leave=False):
        first, obs, info = place_probe(env, st)
        recovery.reset(first, ever_closed=st.ever_closed)
        d0.append(np.linalg.norm(manifold - info["ee_pos"], axis=1).min())
        for _ in range(steps):
            pinfo = recovery.assess(obs)
            flags += pinfo["zero_gradient"]
            a = np.r_[np.clip(pinfo["recovery_action"], -0.025, 0.025), float(st.closed)].astype(np.float32)
            obs, _, term, trunc, info = env.step(a)
        d1.append(np.linalg.norm(manifold - info["ee_pos"], axis=1).min())
    env.close()
    d0, d1 = np.array(d0), np.array(d1)
    outside = d0 > radius  # the manifold is every demo's path, so a displaced state can land on another's
    return {"success_rate": float((d1 <= radius).mean()), "starts": n,
            "within_radius_at_start": float((d0 <= radius).mean()),
            "success_rate_from_outside": float((d1[outside] <= radius).mean()) if outside.any() else None,
            "starts_outside": int(outside.sum()), "steps": steps, "radius_m": radius,
            "start_distance_cm_median": float(np.median(d0) * 100), "final_distance_cm_median": float(np.median(d1) * 100),
            "final_distance_cm_p90": float(np.percentile(d1, 90) * 100), "zero_gradient_steps": int(flags)}
