"""Why pick-and-drop episodes fail: each episode of one `b2m eval` cell sorted into one outcome.

    python benchmarks/failure_modes.py --results results --condition perturbed --seed 1
    python benchmarks/failure_modes.py --results results --condition perturbed --seed 1 --bc-only
    python benchmarks/failure_modes.py --results results --condition perturbed --seed 0 --magnitude 0.15
    python benchmarks/failure_modes.py --results results --seed 1 --density density-pick-and-drop-phases3
    python benchmarks/failure_modes.py --results results --seed 0 --bc-only --carry --magnitude 0.20
    python benchmarks/failure_modes.py --results results --condition nominal --seed 0 --action-noise 0.01
    python benchmarks/failure_modes.py --results results --policy bc-pick-and-drop-shift1 --seed 3 \
        --encoder encoder-carry --density density-pick-and-drop-carry
    python benchmarks/failure_modes.py --results results --policy bc-pick-and-drop-shift1 --seed 0 \
        --blend tangent --gate-persist 3 --gate-release 8
    python benchmarks/failure_modes.py --pool benchmarks/results/failures-<...>-seed{0,1,2}-<...>.json \
        --pool-out benchmarks/results/failures-pooled-<...>.json     (several seeds' episodes, one summary)

Same episodes, seeds and protocol as `b2m eval` (``--seed 1`` is disjoint from the tables' seed 0).
Outcomes, first match wins:
- drop: the task is done;
- grasped, no drop: it held the object but ran out of time (or dropped it outside the bin);
  ``end`` says which: still held (with the tip's horizontal distance to the bin's centre), let go on the
  table, or let go above it (on the bin's rim);
- closed near / far from the object: the first close came where the env cannot grasp, within
  5 cm of the object (a placement error) or farther (a spurious close; rho_bar at that
  moment is kept, below 0.5 meaning the state looked off the demonstrations);
- never closed, stalled: the tip moved under 2 cm in the last 20 steps, over 5 cm from the object;
- never closed, moving: the rest (still on its way when time ran out).
For stalled episodes it also reports rho_bar and the cosine between BC's and the recovery's
xyz actions over those last 20 steps: a cosine near -1 means the two cancel in the blend.
``--action-noise S``: b2m's actuation noise (``b2m eval --action-noise``) on every step the policy sends.
Every episode that closes also keeps the tip's offset from the cylinder (horizontal, and height above its centre)
over the last 5 steps into its first close (``pre_close_xy_cm``, ``pre_close_z_cm``), and the summary their
step-by-step medians for near misses and drops: whether a near miss closed while still closing in or beside it.
It also keeps that close's final descent (``descent_xy_cm``): the horizontal offset at the tip's last step above
6 cm before the close, and where the tip first came below 5 and 3 cm, with the steps from that top to the close,
and the side the tip came in from into that close (``approach_angle_deg``: the cylinder-to-tip direction at the tip's
last step 4 cm or more away, against that direction at the episode's first step; ``approach_angle_signed_deg`` the
same, positive counter-clockwise seen from above; ``approach_world_deg`` the direction itself, from the world's +x
axis; `approach_side.py` splits by them).
``--carry``: the push with the object in hand of `benchmarks/carry_push.sh` (begun 5 steps after
the first grasp, gripper held closed); ``--quadrant 2``: theta ~ U[pi/2, pi), away from the bin. Writes ``benchmarks/results/failures-<policy>-<condition>-seed<seed>.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from b2m.config import CARRY_PUSH, OTHER_QUADRANT, EvalConfig, PerturbationConfig
from b2m.envs.tabletop import object_in_hand
from b2m.evaluate import rollout
from b2m.models.checkpoint import write_json

LAST = 20  # steps at the end of an episode in which a stall is measured
PATH = 5  # steps before the first close whose tip-to-object offsets are kept
FAR = 0.05  # m: a close (or a stall) this far from the object is not a near miss
ON_TABLE_Z = 0.04  # m: a released cylinder's centre above this rests on something (the bin's rim), not the table
TOP_Z = 0.06  # m: the tip's last step above this before the first close is where its final descent starts
DESCENT_Z = (0.05, 0.03)  # m: tip heights at which that descent's horizontal offset is read
START_BINS_CM = (0.0, 1.0, 1.5, 2.0, 3.0, float("inf"))  # the descents' offsets at their top, binned in the summary
APPROACH_R = 0.04  # m: the side a close comes in from is read at the tip's last step this far (horizontally) from the cylinder


def _episode(i: int) -> dict:
    steps: list[dict] = []

    def on_step(t, info, a, pinfo, forced):
        steps.append({"t": t, "ee": info["ee_pos"].copy(), "rel": info["ee_pos"] - info["object_pos"],
                      "close": float(a[3]) >= 0.5 and not forced, "rho_bar": pinfo.get("rho_bar"),
                      "bc": pinfo.get("bc_action"), "rec": pinfo.get("recovery_action"),
                      "held": bool(info["grasped"]), "object_z": float(info["object_pos"][2]),
                      "bin_xy": float(np.linalg.norm((info["ee_pos"] - info["target_pos"])[:2]))})

    W = rollout._W
    rec = rollout.run_episode(W["cfg"], i, W["agent"], W["env"], on_step=on_step)
    return classify(rec, steps)


def classify(rec: dict, steps: list[dict]) -> dict:
    out = {"episode": rec["episode"], "length": rec["length"], "grasp": rec["grasp_success"], "drop": rec["drop_success"]}
    closes = [s for s in steps if s["close"]]
    out["first_close_step"] = closes[0]["t"] if closes else None
    if closes:  # tip minus object at the first close: beside it (xy) or above it (z)?
        rel = closes[0]["rel"] * 100
        out["close_offset_xy_cm"], out["close_offset_z_cm"] = float(np.linalg.norm(rel[:2])), float(rel[2])
        # the path into that close: was the tip still closing in on the cylinder, or standing beside it?
        i = next(k for k, st in enumerate(steps) if st is closes[0])  # by identity: steps hold arrays
        path = [st["rel"] * 100 for st in steps[max(0, i - PATH): i + 1]]
        out["pre_close_xy_cm"] = [round(float(np.linalg.norm(r[:2])), 3) for r in path]
        out["pre_close_z_cm"] = [round(float(r[2]), 3) for r in path]
        out.update(_descent(steps[: i + 1]))
        out.update(_approach(steps[: i + 1]))
    if steps and steps[0]["rho_bar"] is not None:  # BC+R: how long recovery had the larger share, and where it closed
        out["steps_rho_bar_below_half"] = sum(s["rho_bar"] < 0.5 for s in steps)
        out["first_close_rho_bar"] = closes[0]["rho_bar"] if closes else None
    if rec["drop_success"]:
        out["outcome"] = "drop"
    elif rec["grasp_success"]:
        out["outcome"] = "grasped, no drop"
        last = steps[-1]  # the state before the last action
        out["end"] = ("held" if last["held"] else
                      "let go above the table (on the bin's rim)" if last["object_z"] > ON_TABLE_Z else
                      "let go on the table")
        if last["held"]:
            out.update(_tail(steps))
            out["held_tip_to_bin_xy_cm"] = last["bin_xy"] * 100  # where it ended up holding the cylinder
    elif closes and not object_in_hand(-closes[0]["rel"]):
        d = float(np.linalg.norm(closes[0]["rel"]))
        out["outcome"] = "closed near the object, off it" if d < FAR else "closed far from the object"
        out["close_distance_cm"], out["close_rho_bar"] = d * 100, closes[0]["rho_bar"]
        out["close_steps_since_handback"] = _since_handback(steps, closes[0]["t"])
    elif closes:
        out["outcome"] = "closed on the object, no lift"
    else:
        far = float(np.linalg.norm(steps[-LAST:][-1]["rel"]))
        out.update(_tail(steps))
        stalled = out["last_moved_cm"] < 2 and far > FAR
        out["outcome"] = "never closed, stalled" if stalled else "never closed, moving"
        out["final_object_distance_cm"] = far * 100
    return out


def _descent(steps: list[dict]) -> dict:
    """The final descent into the first close (the last element of steps): from the tip's last step above TOP_Z,
    the horizontal offset from the cylinder there and where the tip first comes below each DESCENT_Z, in cm
    (None where it never came below that height), and the steps from there to the close. Nothing if the tip
    was never above TOP_Z before the close."""
    top = max((k for k, st in enumerate(steps) if st["ee"][2] > TOP_Z), default=None)
    if top is None:
        return {}
    xy = [round(float(np.linalg.norm(steps[top]["rel"][:2])) * 100, 3)]
    for z in DESCENT_Z:
        k = next((k for k in range(top, len(steps)) if steps[k]["ee"][2] < z), None)
        xy.append(None if k is None else round(float(np.linalg.norm(steps[k]["rel"][:2])) * 100, 3))
    return {"descent_xy_cm": xy, "descent_steps": len(steps) - 1 - top}


def approach_index(rel_xy: np.ndarray) -> int | None:
    """Index of the last row of ``rel_xy`` (T, 2), tip minus cylinder in m, at least APPROACH_R from the cylinder:
    where the side a close comes in from is read. None if the tip was never that far away."""
    far = np.flatnonzero(np.linalg.norm(rel_xy, axis=1) >= APPROACH_R)
    return int(far[-1]) if len(far) else None


def _approach(steps: list[dict]) -> dict:
    """The side the tip came in from into its first close (the last of ``steps``): the angle (degrees) between the
    cylinder-to-tip direction at :func:`approach_index` and that direction at the episode's first step (the way the
    demonstrations come in), unsigned and signed (positive counter-clockwise seen from above), and the direction
    itself in the world. Nothing if the tip was never APPROACH_R away."""
    k = approach_index(np.array([st["rel"][:2] for st in steps]))
    if k is None:
        return {}
    u, u0 = steps[k]["rel"][:2], steps[0]["rel"][:2]
    signed = float(np.degrees(np.arctan2(u0[0] * u[1] - u0[1] * u[0], np.dot(u0, u))))
    return {"approach_angle_deg": round(abs(signed), 2), "approach_angle_signed_deg": round(signed, 2),
            "approach_world_deg": round(float(np.degrees(np.arctan2(u[1], u[0]))), 2),  # from +x, counter-clockwise
            "approach_steps_before_close": len(steps) - 1 - k}


def _since_handback(steps: list[dict], t: int) -> int | None:
    """Steps from the last step before t with the gate below 0.5 (recovery's larger share) to step t; None if none."""
    low = [s["t"] for s in steps if s["t"] <= t and s["rho_bar"] is not None and s["rho_bar"] < 0.5]
    return None if not low else t - low[-1]


def _tail(steps: list[dict]) -> dict:
    """How far the tip moved over the last LAST steps, and (BC+R) the mean rho_bar and BC-recovery cosine there."""
    tail = steps[-LAST:]
    out = {"last_moved_cm": float(np.linalg.norm(tail[-1]["ee"] - tail[0]["ee"])) * 100}
    if tail[0]["rec"] is not None:
        out["rho_bar_last_mean"] = float(np.mean([s["rho_bar"] for s in tail]))
        cos = [np.dot(s["bc"][:3], s["rec"]) / (np.linalg.norm(s["bc"][:3]) * np.linalg.norm(s["rec"]) + 1e-12)
               for s in tail]
        out["bc_recovery_cosine_last_mean"] = float(np.mean(cos))
    return out


def summarize(eps: list[dict]) -> dict:
    counts: dict[str, int] = {}
    for e in eps:
        counts[e["outcome"]] = counts.get(e["outcome"], 0) + 1
    stalled = [e for e in eps if e["outcome"] == "never closed, stalled" and "rho_bar_last_mean" in e]
    s = {"episodes": len(eps), "outcomes": dict(sorted(counts.items(), key=lambda kv: -kv[1]))}
    ends: dict[str, int] = {}
    for e in eps:
        if "end" in e:
            ends[e["end"]] = ends.get(e["end"], 0) + 1
    if ends:
        s["grasped_no_drop_end"] = ends
    near = [e["close_distance_cm"] for e in eps if e["outcome"] == "closed near the object, off it"]
    far = [e for e in eps if e["outcome"] == "closed far from the object"]
    if near:
        s["closed_near_distance_cm_median"] = float(np.median(near))
        ne = [e for e in eps if e["outcome"] == "closed near the object, off it"]
        s["closed_near_offset_xy_cm_median"] = float(np.median([e["close_offset_xy_cm"] for e in ne]))
        s["closed_near_offset_z_cm_median"] = float(np.median([e["close_offset_z_cm"] for e in ne]))
        since = [e["close_steps_since_handback"] for e in ne if e["close_steps_since_handback"] is not None]
        if since:  # BC+R whose gate had fallen before the close
            s["closed_near_after_gate_fell"] = len(since)
            s["closed_near_steps_since_handback_median"] = float(np.median(since))
    if far:
        s["closed_far_distance_cm_median"] = float(np.median([e["close_distance_cm"] for e in far]))
        rbs = [e["close_rho_bar"] for e in far if e["close_rho_bar"] is not None]
        if rbs:  # BC+recovery only
            s["closed_far_at_rho_bar_below_half"] = sum(rb < 0.5 for rb in rbs)
    firsts = [e["first_close_step"] for e in eps if e["first_close_step"] is not None]
    if firsts:
        s["first_close_step_median"] = float(np.median(firsts))
    dropped = [e for e in eps if e["outcome"] == "drop" and "close_offset_z_cm" in e]
    if dropped:  # where a close that worked came: how far above the cylinder's centre BC closes when it succeeds
        s["drop_close_offset_xy_cm_median"] = float(np.median([e["close_offset_xy_cm"] for e in dropped]))
        s["drop_close_offset_z_cm_median"] = float(np.median([e["close_offset_z_cm"] for e in dropped]))
    for name, group in (("closed_near", [e for e in eps if e["outcome"] == "closed near the object, off it"]),
                        ("drop", [e for e in eps if e["outcome"] == "drop"])):
        full = [e for e in group if len(e.get("pre_close_xy_cm", [])) == PATH + 1]
        if full:  # medians step by step, from PATH steps before the first close to the close
            s[f"{name}_pre_close_xy_cm_median"] = [round(float(np.median(c)), 2) for c in zip(*(e["pre_close_xy_cm"] for e in full))]
            s[f"{name}_pre_close_z_cm_median"] = [round(float(np.median(c)), 2) for c in zip(*(e["pre_close_z_cm"] for e in full))]
        down = [e for e in group if "descent_xy_cm" in e]
        if down:  # the final descent: offset at its top, at 5 and at 3 cm (medians over the episodes that got there)
            s[f"{name}_descent_xy_cm_median"] = [
                None if not (c := [v for v in col if v is not None]) else round(float(np.median(c)), 2)
                for col in zip(*(e["descent_xy_cm"] for e in down))]
            s[f"{name}_descent_steps_median"] = float(np.median([e["descent_steps"] for e in down]))
    starts = [e for e in eps if "descent_xy_cm" in e]
    if starts:  # every final descent by how far off the centre it began, and what came of it
        bins: dict[str, dict[str, int]] = {}
        for lo, hi in zip(START_BINS_CM[:-1], START_BINS_CM[1:]):
            inbin = [e for e in starts if lo <= e["descent_xy_cm"][0] < hi]
            near = sum(e["outcome"] == "closed near the object, off it" for e in inbin)
            drop = sum(e["outcome"] == "drop" for e in inbin)
            bins[f"{lo:g}-{hi:g} cm"] = {"descents": len(inbin), "drop": drop, "closed near": near,
                                         "other": len(inbin) - drop - near}
        s["descent_start_xy_cm_bins"] = bins
    below = [e["steps_rho_bar_below_half"] for e in eps if "steps_rho_bar_below_half" in e]
    if below:
        s["steps_rho_bar_below_half_mean"] = float(np.mean(below))
        s["first_close_rho_bar_below_half"] = sum(e["first_close_rho_bar"] is not None and e["first_close_rho_bar"] < 0.5
                                                  for e in eps if "first_close_rho_bar" in e)
    if stalled:
        s["stalled_rho_bar_last_median"] = float(np.median([e["rho_bar_last_mean"] for e in stalled]))
        s["stalled_bc_recovery_cosine_median"] = float(np.median([e["bc_recovery_cosine_last_mean"] for e in stalled]))
    held = [e for e in eps if e.get("end") == "held"]
    if held:
        s["held_last_moved_cm_median"] = float(np.median([e["last_moved_cm"] for e in held]))
        s["held_tip_to_bin_xy_cm_median"] = float(np.median([e["held_tip_to_bin_xy_cm"] for e in held]))
        withr = [e for e in held if "rho_bar_last_mean" in e]
        if withr:
            s["held_rho_bar_last_median"] = float(np.median([e["rho_bar_last_mean"] for e in withr]))
            s["held_bc_recovery_cosine_median"] = float(np.median([e["bc_recovery_cosine_last_mean"] for e in withr]))
    return s


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--policy", default="bc-pick-and-drop", help="BC run under <results>/runs")
    p.add_argument("--condition", default="perturbed", choices=("nominal", "perturbed"))
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=1, help="evaluation seed (the tables use 0)")
    p.add_argument("--bc-only", action="store_true", help="BC alone instead of BC+recovery")
    p.add_argument("--encoder", default="encoder", help="encoder run under <results>/runs (BC+R)")
    p.add_argument("--density", default="density-pick-and-drop",
                   help="density run under <results>/runs; another than the default adds -<name> to the output name")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--magnitude", type=float, default=None,
                   help="push magnitude in m (default: the protocol's); the output name gets -m<cm>cm")
    p.add_argument("--blend", default="linear", choices=("linear", "tangent"),
                   help="BC+R's blend (default: the paper's linear one, which the README's numbers here use)")
    p.add_argument("--gate-persist", type=int, default=1, help="`b2m eval --gate-persist` (BC+R); -p<K>-r<R> in the name")
    p.add_argument("--gate-release", type=int, default=1, help="`b2m eval --gate-release` (BC+R)")
    p.add_argument("--carry", action="store_true",
                   help="push mid-carry: 5 steps after the first grasp, with the gripper held closed")
    p.add_argument("--quadrant", type=int, default=1, choices=(1, 2),
                   help="1: theta ~ U[0, pi/2) (the authors'); 2: U[pi/2, pi), away from the bin along x (-q2)")
    p.add_argument("--action-noise", type=float, default=0.0,
                   help="std (m) of actuation noise on each step the policy sends (`b2m eval --action-noise`); -n<cm>cm")
    p.add_argument("--tag", default="", help="appended to the output name (e.g. the machine), so older outputs stay")
    p.add_argument("--pool", nargs="+", type=Path, default=None, metavar="JSON",
                   help="run nothing: summarize the episodes of these outputs of this script together (e.g. seeds 0-2)")
    p.add_argument("--pool-out", type=Path, default=None, help="with --pool: where to write the pooled summary")
    a = p.parse_args()
    if a.pool:
        eps = [e for f in a.pool for e in json.loads(f.read_text())["episodes"]]
        pooled = {"files": [str(f) for f in a.pool], "summary": summarize(eps)}
        if a.pool_out:
            write_json(a.pool_out, pooled)
        for k, v in pooled["summary"].items():
            print(f"{k}: {v}")
        return
    runs = a.results / "runs"
    extra = {} if a.bc_only else {"encoder": runs / a.encoder, "density": runs / a.density, "blend": a.blend,
                                  "gate_persist": a.gate_persist, "gate_release": a.gate_release}
    cfg = EvalConfig(task="pick-and-drop", policy=runs / a.policy, condition=a.condition, episodes=a.episodes,
                     seed=a.seed, workers=a.workers, action_noise=a.action_noise, **extra,
                     perturbation=PerturbationConfig(
                         **({} if a.magnitude is None else {"magnitude": a.magnitude}),
                         **(CARRY_PUSH if a.carry else {}), **(OTHER_QUADRANT if a.quadrant == 2 else {})))
    eps = rollout.map_episodes(cfg, _episode, desc=f"failure modes {a.policy} {a.condition}")
    method = "bc" if a.bc_only else "bcr"
    result = {"policy": a.policy, "method": method, "condition": a.condition, "seed": a.seed,
              "magnitude_m": cfg.perturbation.magnitude, "carry": a.carry, "summary": summarize(eps), "episodes": eps}
    tag = ("-carry" if a.carry else "") + ("" if a.magnitude is None else f"-m{round(a.magnitude * 100)}cm")
    tag += "" if a.quadrant == 1 else f"-q{a.quadrant}"
    tag += "" if not a.action_noise else f"-n{100 * a.action_noise:g}cm"
    tag += "" if a.bc_only or a.blend == "linear" else f"-{a.blend}"  # BC alone has no blend
    tag += "" if a.bc_only or (a.gate_persist, a.gate_release) == (1, 1) else f"-p{a.gate_persist}-r{a.gate_release}"
    tag += "" if a.bc_only or a.density == "density-pick-and-drop" else f"-{a.density}"
    tag += "" if a.bc_only or a.encoder == "encoder" else f"-{a.encoder}"
    tag += f"-{a.tag}" if a.tag else ""
    out = Path(f"benchmarks/results/failures-{a.policy}-{method}-{a.condition}-seed{a.seed}{tag}.json")
    write_json(out, result)
    print(out)
    for k, v in result["summary"].items():
        print(f"{k}: {v}")


if __name__ == "__main__":
    main()
