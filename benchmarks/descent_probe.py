"""Where each pick-and-drop BC starts down towards the cylinder, and how hard it lines up on the way.

    python benchmarks/descent_probe.py --data results/data/pick-and-drop.hdf5 \
        --policies results/runs/bc-pick-and-drop results/runs/bc-pick-and-drop-shift1 ... \
        --out benchmarks/results/descent-probe-seed0.json

Why: the shifted-action BC (``--shift-actions 1``) comes down 2-3 cm beside the cylinder in closed loop
far more often than the tables' BC, while its close is timed like theirs (benchmarks/close_timing.py).
The demonstrator works in phases: it lines up above the cylinder at the approach height (7 cm) until
it is within 0.8 cm of the centre, then descends, correcting sideways on the way. A BC trained on the
next command sees, on the last frame of the lining-up, the first command of the descent. The reading to
test: the shifted BC starts down while still 1-2 cm off, and on the way down (tip 1-3 cm off the centre,
states the demonstrations hardly visit) it corrects sideways too little to make up for it.

Two measurements, neither of which trains anything:

1. Open loop on the valid episodes (``mask/valid``, which no BC trained on): every frame before the
   gripper first closes goes through BC. The frames at the approach height (tip above 6 cm) are binned
   by the tip's horizontal distance to the cylinder's centre; per bin, the fraction in which the BC's
   command descends (dz < -1 cm), beside the same fraction for the recorded command of that frame (the
   tables' BC's label) and of the next frame (the shifted BC's label), and the median speed towards the
   centre of each (whether the probes' weak lining-up, below, is also BC's on the demonstrations' own frames).
2. States off the demonstrations: for each valid episode the env is rebuilt from its seed (same object,
   same o_0), the tip is put, gripper open, at a height of 7, 5 or 3 cm and R = 0-4 cm beside the
   cylinder's centre (eight directions), and each BC's command is read there: its dz, its speed towards
   the centre (inward, cm per step) and that speed over R (the share of the offset it would make up in
   one step; the demonstrator's descent commands 0.5), over all eight directions and apart for those on
   the side the demonstrations come in from (within 60 degrees of the tip's start, the same for every
   episode) and the others, which a BC that read the offset only from the way in would not line up from.
   The demonstrator's clean command at the same states is given beside it (its lining-up at 7 cm when
   R >= 0.8 cm, its descent otherwise).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import b2m
from b2m.data import open_dataset
from b2m.envs import make_env
from b2m.experts.pick_and_drop import APPROACH_Z, GRASP_Z, PickAndDropExpert
from b2m.models.checkpoint import write_json
from close_timing import DIRECTIONS, agent_shift, closing_episodes, first_close, open_frames, parse_args

HEIGHTS_CM = (7, 5, 3)
RADII_CM = (0, 1, 2, 3, 4)
BINS_CM = (0.0, 0.8, 1.5, 2.5, 4.0, np.inf)  # horizontal distance bins at the approach height
DESCENDS_CM = -1.0  # a command with dz below this descends (the lining-up commands hold the height)
APPROACH_FRAME_Z = 0.06  # frames with the tip above this count as at the approach height


def open_loop(agent, episodes: list) -> dict:
    """Per horizontal-distance bin at the approach height: how often BC, this frame's and the next frame's labels
    descend, and their median speeds towards the centre (cm per step)."""
    rows = {k: {"frames": 0, "bc": 0, "label_now": 0, "label_next": 0} for k in bin_labels()}
    inward: dict[str, dict[str, list]] = {k: {"bc": [], "label_now": [], "label_next": []} for k in bin_labels()}
    for ep in episodes:
        n = open_frames(ep)
        a = agent.bc.predict(ep.image[:n], ep.gripper[:n])[:, :3].numpy()
        off = ep.ee_pos[:n, :2] - ep.object_pos[:n, :2]
        r = np.linalg.norm(off, axis=1)
        for t in np.flatnonzero(ep.ee_pos[: n - 1, 2] > APPROACH_FRAME_Z):  # n - 1: the next frame's label exists
            k = bin_of(r[t] * 100)
            row = rows[k]
            row["frames"] += 1
            for name, cmd in (("bc", a[t]), ("label_now", ep.actions[t, :3]), ("label_next", ep.actions[t + 1, :3])):
                row[name] += int(cmd[2] * 100 < DESCENDS_CM)
                if r[t] > 0:
                    inward[k][name].append(-float(cmd[:2] @ off[t]) / r[t] * 100)
    for k, row in rows.items():
        row |= {f"inward_cm_{name}": round(float(np.median(v)), 3) for name, v in inward[k].items() if v}
    return rows


def bin_labels() -> list[str]:
    return [f"{lo:g}-{hi:g} cm" for lo, hi in zip(BINS_CM[:-1], BINS_CM[1:])]


def bin_of(r_cm: float) -> str:
    i = int(np.searchsorted(BINS_CM, r_cm, side="right")) - 1
    return bin_labels()[i]


def probe_states(ds, episodes: list) -> dict[str, dict[str, np.ndarray]]:
    """{label: {"image": (K, H, W, 3), "offset": (K, 2) tip minus centre in m, "demonstrator": (K, 3) clean command,
    "start_side": (K,) whether the offset points within 60 degrees of the tip's start, the side the demonstrations
    come in from}}."""
    env = make_env(ds.task, **ds.env_kwargs)
    expert = PickAndDropExpert()
    angles = 2 * np.pi * np.arange(DIRECTIONS) / DIRECTIONS
    out: dict[str, dict[str, list]] = {}
    for ep in episodes:
        tc = first_close(ep.actions[:, 3], 0.5)
        obj = ep.object_pos[tc].astype(float)
        home = ep.ee_pos[0, :2] - obj[:2]
        home /= np.linalg.norm(home)
        for h in HEIGHTS_CM:
            for r in RADII_CM:
                row = out.setdefault(f"z {h} cm, {r} cm off", {"image": [], "offset": [], "demonstrator": [], "start_side": []})
                for a in angles if r else angles[:1]:
                    off = r / 100 * np.array([np.cos(a), np.sin(a)])
                    pos = np.array([obj[0] + off[0], obj[1] + off[1], h / 100])
                    env.reset(seed=int(ep.attrs["seed"]))
                    env.teleport(pos, obj, closed=False)
                    obs, _ = env.observe()
                    lining_up = h / 100 >= APPROACH_Z - 1e-9 and r / 100 >= 0.008
                    goal = np.array([obj[0], obj[1], APPROACH_Z if lining_up else GRASP_Z])
                    row["image"].append(obs["image"])
                    row["offset"].append(off)
                    row["demonstrator"].append(expert.towards(pos, goal))
                    row["start_side"].append(r > 0 and float(off @ home) / np.linalg.norm(off) >= 0.5)
    env.close()
    return {k: {f: np.stack(v) for f, v in row.items()} for k, row in out.items()}


def side_stats(a: np.ndarray, state: dict) -> dict:
    """command_stats over all the states of one probe, and apart over those on the start's side and the others."""
    side = state["start_side"]
    out = command_stats(a, state["offset"])
    if side.any():
        out |= {"start_side": command_stats(a[side], state["offset"][side]),
                "other_sides": command_stats(a[~side], state["offset"][~side])}
    return out


def command_stats(a: np.ndarray, off: np.ndarray) -> dict:
    """Medians over the states: dz, the inward speed, inward over R, all in cm per step; the share descending."""
    r = np.linalg.norm(off, axis=1)
    inward = -(a[:, :2] * off).sum(1) / np.where(r > 0, r, 1)  # 0 cm off: no direction, reported as 0
    s = {"states": len(a), "dz_cm": round(float(np.median(a[:, 2])) * 100, 3),
         "descends": int((a[:, 2] * 100 < DESCENDS_CM).sum())}
    if r.max() > 0:
        s |= {"inward_cm": round(float(np.median(inward)) * 100, 3),
              "inward_over_offset": round(float(np.median(inward / np.where(r > 0, r, 1))), 3)}
    return s


def main() -> None:
    args = parse_args(__doc__)
    with open_dataset(args.data) as ds:
        eps = closing_episodes(ds, "the pick-and-drop descent")
        states = probe_states(ds, eps)
    out = {"data": args.data, "valid_episodes": len(eps), "descends_below_cm": DESCENDS_CM,
           "demonstrator_probes": {k: side_stats(s["demonstrator"], s) for k, s in states.items()},
           "policies": []}
    for run in args.policies:
        agent = b2m.load_policy(run)
        probes = {}
        for k, s in states.items():
            a = agent.bc.predict(s["image"], np.zeros((len(s["image"]), 1), np.float32))[:, :3].numpy()
            probes[k] = side_stats(a, s)
        out["policies"].append({"policy": run, "shift_actions": agent_shift(run),
                                "open_loop_at_approach_height": open_loop(agent, eps), "probes": probes})
    write_json(Path(args.out), out)
    print(f"{len(eps)} valid episodes")
    for r in out["policies"]:
        print(f"{r['policy']} (shift {r['shift_actions']})")
        print("   open loop, descending at 7 cm (BC / label now / label next, of frames): " + "; ".join(
            f"{k} {v['bc']}/{v['label_now']}/{v['label_next']} of {v['frames']} "
            f"(inward {v.get('inward_cm_bc', 0):+.2f}/{v.get('inward_cm_label_now', 0):+.2f}/{v.get('inward_cm_label_next', 0):+.2f})"
            for k, v in r["open_loop_at_approach_height"].items()))
        for h in HEIGHTS_CM:
            print(f"   z {h} cm: " + "; ".join(
                f"{rr} cm: dz {p['dz_cm']:+.2f} in {p.get('inward_cm', 0):+.2f} ({p.get('inward_over_offset', 0):.2f}; "
                f"start side {p.get('start_side', {}).get('inward_cm', 0):+.2f}, other {p.get('other_sides', {}).get('inward_cm', 0):+.2f}) "
                f"desc {p['descends']}/{p['states']}"
                for rr in RADII_CM for p in [r["probes"][f"z {h} cm, {rr} cm off"]]))
    print("demonstrator: " + "; ".join(f"{k}: dz {v['dz_cm']:+.2f} in {v.get('inward_cm', 0):+.2f}"
                                       for k, v in out["demonstrator_probes"].items()))


if __name__ == "__main__":
    main()
