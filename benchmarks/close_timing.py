"""When each pick-and-drop BC first closes on the demonstrations it never trained on, against the demonstrator.

    python benchmarks/close_timing.py --data results/data/pick-and-drop.hdf5 \
        --policies results/runs/bc-pick-and-drop results/runs/bc-pick-and-drop-shift1 ... \
        --out benchmarks/results/close-timing-seed0.json

Why: with a long gate release the shifted-action BC (``--shift-actions 1``, each image paired with the
demonstrator's *next* command) closes beside or above the cylinder far more often than the tables' BC
(benchmarks/failure_modes.py). The demonstrator descends to the grasp height, then closes standing still.
A BC trained on the next command sees the close label on the frame *before* the demonstrator's close,
the last frame of the descent, so the reading is that it learned to close one step early, higher up
and before the last horizontal correction. This measures that open loop, on the valid episodes (the
dataset's ``mask/valid``, which no BC trained on), so closed-loop drift plays no part: each frame with
the gripper open goes through BC as in ``b2m eval`` (its calibrated close threshold), and the first
frame whose p(close) reaches the threshold is BC's close. Per BC it reports how many frames that is
before (-) or after (+) the demonstrator's first close, and the tip's offset from the object there
(horizontal distance and height above the object's centre, in cm), beside the demonstrator's own.

Then the states a closed loop reaches: for each valid episode the env is rebuilt from its seed (same
object, same o_0), the tip is put at the demonstrator's close height and R cm beside the object's centre
(R = 0..5, eight directions) or right above it and H cm higher (H = 1..4), gripper open, and each BC's
close is read there. The fraction of such states where a BC would close is how selective its close is:
a BC that closes 2-3 cm beside the cylinder misses it (the env grasps within 1.6 cm of the centre).
A BC that has not closed by the demonstrator's close is counted under ``not_closed_while_open``: after it
the demonstration's gripper is closed, so BC's close can no longer be read there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import b2m
from b2m.data import open_dataset
from b2m.envs import make_env
from b2m.models.checkpoint import write_json


def first_close(p: np.ndarray, threshold: float) -> int | None:
    hit = np.flatnonzero(p >= threshold)
    return int(hit[0]) if len(hit) else None


def offsets(ep, t: int) -> tuple[float, float]:
    """The tip's horizontal distance to the object and its height above the object's centre at frame t, in cm."""
    d = ep.ee_pos[t] - ep.object_pos[t]
    return float(np.linalg.norm(d[:2]) * 100), float(d[2] * 100)


def stats(x: list[float]) -> dict:
    a = np.asarray(x, float)
    return {"n": len(a), "mean": round(float(a.mean()), 3), "median": round(float(np.median(a)), 3)} if len(a) else {"n": 0}


def open_frames(ep) -> int:
    """How many frames the episode opens with before its gripper first closes (it is open at reset)."""
    closed = np.flatnonzero(ep.gripper[:, 0] >= 0.5)
    return int(closed[0]) if len(closed) else len(ep)


def time_policy(agent, episodes: list) -> dict:
    th = agent.gripper_threshold
    lag, horiz, height, p_before, p_at, never = [], [], [], [], [], 0
    for ep in episodes:
        tc = first_close(ep.actions[:, 3], 0.5)
        n = open_frames(ep)
        p = agent.bc.predict(ep.image[:n], ep.gripper[:n])[:, 3].numpy()
        tb = first_close(p, th)
        if tb is None:
            never += 1
            continue
        lag.append(tb - tc)
        h, z = offsets(ep, tb)
        horiz.append(h)
        height.append(z)
        p_before.append(float(p[tc - 1]))
        p_at.append(float(p[tc]))
    counts = {int(k): int(v) for k, v in zip(*np.unique(lag, return_counts=True))}
    return {"gripper_threshold": th, "episodes": len(episodes), "not_closed_while_open": never, "frames_vs_demonstrator": counts, "lag": stats(lag),
            "horizontal_cm": stats(horiz), "height_cm": stats(height),
            "p_close_frame_before": stats(p_before), "p_close_at_demonstrator_close": stats(p_at)}


RADII_CM = (0, 1, 2, 3, 4, 5)
HEIGHTS_CM = (1, 2, 3, 4)
DIRECTIONS = 8


def probe_images(ds, episodes: list) -> dict[str, np.ndarray]:
    """Images of the tip beside / above each episode's object, gripper open: {label: (E*K, H, W, 3)}."""
    env = make_env(ds.task, **ds.env_kwargs)
    angles = 2 * np.pi * np.arange(DIRECTIONS) / DIRECTIONS
    images: dict[str, list] = {f"beside {r} cm": [] for r in RADII_CM} | {f"above +{h} cm": [] for h in HEIGHTS_CM}
    for ep in episodes:
        tc = first_close(ep.actions[:, 3], 0.5)
        obj, z = ep.object_pos[tc].astype(float), float(ep.ee_pos[tc, 2])
        spots = {f"beside {r} cm": [(obj[0] + r / 100 * np.cos(a), obj[1] + r / 100 * np.sin(a), z)
                                    for a in (angles if r else angles[:1])] for r in RADII_CM}
        spots |= {f"above +{h} cm": [(obj[0], obj[1], z + h / 100)] for h in HEIGHTS_CM}
        for label, where in spots.items():
            for pos in where:
                env.reset(seed=int(ep.attrs["seed"]))
                env.teleport(np.array(pos), obj, closed=False)
                obs, _ = env.observe()
                images[label].append(obs["image"])
    env.close()
    return {k: np.stack(v) for k, v in images.items()}


def probe_policy(agent, images: dict) -> dict:
    out = {}
    for label, ims in images.items():
        p = agent.bc.predict(ims, np.zeros((len(ims), 1), np.float32))[:, 3].numpy()
        out[label] = {"states": len(p), "closes": int((p >= agent.gripper_threshold).sum()),
                      "p_close_median": round(float(np.median(p)), 3)}
    return out


def agent_shift(run: str) -> int:
    return int(json.loads((Path(run) / "config.json").read_text())["train"].get("shift_actions", 0))


def parse_args(doc: str) -> argparse.Namespace:
    """The arguments every probe of the pick-and-drop BCs takes: --data, --policies, --out."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="the pick-and-drop dataset the BCs were trained on")
    ap.add_argument("--policies", nargs="+", required=True, help="BC run folders")
    ap.add_argument("--out", required=True, help="JSON to write")
    return ap.parse_args()


def closing_episodes(ds, measures: str) -> list:
    """The valid (held-out) pick-and-drop episodes in which the demonstrator closes; refuses another task."""
    if ds.task != "pick-and-drop":
        raise SystemExit(f"{ds.path} holds {ds.task!r} demonstrations; this measures {measures}")
    return [e for e in ds.iter_episodes(ds.valid) if (e.actions[:, 3] >= 0.5).any()]


def main() -> None:
    args = parse_args(__doc__)
    with open_dataset(args.data) as ds:
        eps = closing_episodes(ds, "pick-and-drop closes")
        images = probe_images(ds, eps)
    demo_h, demo_z, step_z, step_h = [], [], [], []
    for ep in eps:
        tc = first_close(ep.actions[:, 3], 0.5)
        h, z = offsets(ep, tc)
        hb, zb = offsets(ep, tc - 1)
        demo_h.append(h)
        demo_z.append(z)
        step_h.append(hb - h)
        step_z.append(zb - z)
    out = {"data": args.data, "valid_episodes": len(eps),
           "demonstrator": {"horizontal_cm": stats(demo_h), "height_cm": stats(demo_z),
                            "frame_before_minus_close": {"horizontal_cm": stats(step_h), "height_cm": stats(step_z)}},
           "policies": []}
    for run in args.policies:
        agent = b2m.load_policy(run)
        out["policies"].append({"policy": run, "shift_actions": agent_shift(run)} | time_policy(agent, eps)
                               | {"probes": probe_policy(agent, images)})
    write_json(Path(args.out), out)
    d = out["demonstrator"]
    print(f"{len(eps)} valid episodes; demonstrator closes {d['horizontal_cm']['median']} cm beside, "
          f"{d['height_cm']['median']} cm above the centre; the frame before: "
          f"+{d['frame_before_minus_close']['horizontal_cm']['median']} / +{d['frame_before_minus_close']['height_cm']['median']} cm")
    for r in out["policies"]:
        print(f"{r['policy']} (shift {r['shift_actions']}): frames vs demonstrator {r['frames_vs_demonstrator']}, "
              f"not closed while open {r['not_closed_while_open']}; at its close {r['horizontal_cm'].get('median')} cm beside, "
              f"{r['height_cm'].get('median')} cm above; p(close) the frame before {r['p_close_frame_before'].get('median')}"
              f" (threshold {r['gripper_threshold']:.3f})")
        print("   closes at the probes: " + ", ".join(f"{k} {v['closes']}/{v['states']}" for k, v in r["probes"].items()))


if __name__ == "__main__":
    main()
