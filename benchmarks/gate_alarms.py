"""Where the gate fires on BC's own rollouts: BC drives, the gate only watches.

    python benchmarks/gate_alarms.py --results results --task push --seed 0
    python benchmarks/gate_alarms.py --results results --task pick-and-drop --seed 0
    python benchmarks/gate_alarms.py --results results --task pick-and-drop --seed 1 --driver bcr \
        --lost results/blend/s1-nominal-bc.jsonl results/blend/s1-nominal-linear.jsonl

Runs the episodes of `b2m eval` at nominal (same env seeds, same BC with its calibrated
gripper thresholds) with BC in control, and at every step computes what the BC+R agent of the
reproduce folder (its encoder, density, calibrated eps and eta; the paper's gate) would have
done, without doing it. So every alarm (``rho_bar`` < 0.5, recovery would have had the larger
share of the step) lies on a trajectory BC produced by itself, and the episode's outcome tells
whether the alarm was needed: an alarm in an episode BC solves is a false alarm.

For each step it also measures the tip's distance to the demonstrated path for this start: the
tip positions of the ``--k`` training demonstrations whose object started nearest this
episode's (ground truth, which no policy sees). If the alarms come where the tip is far from
that path, the density is right that BC left the demonstrations (and BC copes off them); if
they come near it, the density is wrong there, and the encoder's latent error at those steps
(``|E(s) - (tip - tip at t=0)|``) says how much of that is the encoder's.

``--driver bcr`` lets the BC+R agent act instead (the gate applied), and ``--lost BC BCR`` runs only
the episodes that BC solved and BC+R did not in two `b2m eval` JSONLs: where the gate first fired
in the episodes recovery lost.

Reports, for the episodes the driver solves and for those it fails: the share with an alarm, the share
of steps in alarm, the tip's distance to the path at alarm steps and at the other steps, the
phase of the first alarm (push: before or after the object moved 1 cm; pick-and-drop: before or
after the first grasp), and the step-level AUROC of ``log rho`` separating the steps within 3 cm
of the path from those farther. A cross-check: with ``--check`` (the same policy's `b2m eval`
JSONL of the same seed) each episode's outcome must equal the one recorded there. Writes
``benchmarks/results/gate-alarms-<task>-seed<seed>[-bcr][-lost][-<tag>].json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from b2m.config import EvalConfig
from b2m.data import open_dataset
from b2m.evaluate import rollout
from b2m.evaluate.offmanifold import auroc
from b2m.models.checkpoint import write_json, write_text
from b2m.recovery.policy import ACTION_HIGH, ACTION_LOW

FAR = 0.03  # m: a tip this far from the demonstrated path is off it, for the step-level AUROC
MOVED = 0.01  # m: the push has begun once the object is this far from its start
OVER_BIN = 0.06  # m: a tip this close (horizontally) to the bin's centre is over the bin
_PATHS: dict[str, object] = {}  # per worker: the training demonstrations' starts and tip positions


class Watched:
    """BC in control; the BC+R agent's gate computed at every step and reported, never applied."""

    def __init__(self, aug) -> None:
        self.aug = aug

    def reset(self, first_obs) -> None:
        self.aug.reset(first_obs)

    def act(self, obs):
        _, info = self.aug.act(obs)  # the gate and pi_R exactly as BC+R computes them, then dropped
        return np.clip(info["bc_action"], ACTION_LOW, ACTION_HIGH).astype(np.float32), info  # BCAgent.act's action


def _demo_paths(data: Path) -> tuple[np.ndarray, list[np.ndarray]]:
    if str(data) not in _PATHS:
        ds = open_dataset(data)
        eps = [ds.episode(n) for n in ds.train]
        _PATHS[str(data)] = (np.stack([e.object_pos[0, :2] for e in eps]), [e.ee_pos for e in eps])
    return _PATHS[str(data)]


def _episode(i: int) -> dict:
    W = rollout._W
    cfg, (data, k, driver, only) = W["cfg"], W["manifold"]  # map_episodes hands its 'manifold' to every worker
    i = i if only is None else only[i]  # the i-th of the chosen episodes
    starts, tips = _demo_paths(Path(data))
    steps: list[dict] = []
    path: list[np.ndarray] = []

    def on_step(t, info, a, pinfo, forced):
        if t == 0:
            near = np.argsort(np.linalg.norm(starts - info["object_pos"][:2], axis=1), kind="stable")[:k]
            path.append(np.concatenate([tips[j] for j in near]))
            steps.append({"object0": info["object_pos"].copy(), "ee0": info["ee_pos"].copy()})
        steps.append({"t": t, "log_rho": float(pinfo["log_rho"]), "rho_bar": float(pinfo["rho_bar"]),
                      "path_m": float(np.linalg.norm(path[0] - info["ee_pos"], axis=1).min()),
                      "moved_m": float(np.linalg.norm((info["object_pos"] - steps[0]["object0"])[:2])),
                      "held": bool(info.get("grasped", False)),
                      "bin_xy_m": float(np.linalg.norm((info["ee_pos"] - info["target_pos"])[:2])) if "target_pos" in info else None,
                      # the encoder's error here: E(s) against the tip's true displacement from the start
                      "latent_err_m": float(np.linalg.norm(pinfo["z"] - (info["ee_pos"] - steps[0]["ee0"])))})

    agent = Watched(W["agent"]) if driver == "bc" else W["agent"]
    rec = rollout.run_episode(cfg, i, agent, W["env"], on_step=on_step)
    return {"episode": i, "seed": rec["seed"], "success": bool(rec.get("drop_success", rec["success"])),
            "steps": steps[1:]}


def summarise(eps: list[dict], task: str) -> dict:
    out = {"episodes": len(eps)}
    if not eps:
        return out
    steps = [s for e in eps for s in e["steps"]]
    alarm = np.array([s["rho_bar"] < 0.5 for s in steps])
    dist = np.array([s["path_m"] for s in steps]) * 100
    err = np.array([s["latent_err_m"] for s in steps]) * 100
    firsts = [next((s for s in e["steps"] if s["rho_bar"] < 0.5), None) for e in eps]
    firsts = [f for f in firsts if f is not None]
    late = (lambda s: s["moved_m"] > MOVED) if task == "push" else (lambda s: s["held"])
    out.update({
        "with_alarm": len(firsts) / len(eps),
        "alarm_step_share": float(alarm.mean()),
        "path_cm_at_alarms_median": float(np.median(dist[alarm])) if alarm.any() else None,
        "path_cm_at_alarms_over_2cm": float((dist[alarm] > 2).mean()) if alarm.any() else None,
        "path_cm_elsewhere_median": float(np.median(dist[~alarm])) if (~alarm).any() else None,
        "latent_err_cm_at_alarms_median": float(np.median(err[alarm])) if alarm.any() else None,
        "latent_err_cm_elsewhere_median": float(np.median(err[~alarm])) if (~alarm).any() else None,
        "first_alarm_step_median": float(np.median([f["t"] for f in firsts])) if firsts else None,
        "first_alarm_after_contact": float(np.mean([late(f) for f in firsts])) if firsts else None,
    })
    if task == "pick-and-drop":  # over the bin with the cylinder in hand: where the encoder misreads (see the docs)
        out["first_alarm_over_bin_holding"] = float(np.mean([f["held"] and f["bin_xy_m"] < OVER_BIN for f in firsts])) if firsts else None
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--task", default="push", choices=("push", "pick-and-drop"))
    p.add_argument("--seed", type=int, default=0, help="evaluation seed (the tables': 0)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--k", type=int, default=5, help="training demonstrations whose object started nearest: the path")
    p.add_argument("--driver", default="bc", choices=("bc", "bcr"),
                   help="bc: BC acts and the gate watches; bcr: the BC+R agent acts (the gate as applied)")
    p.add_argument("--check", type=Path, default=None, help="the same policy's `b2m eval` JSONL of the same seed: outcomes must match")
    p.add_argument("--lost", type=Path, nargs=2, default=None, metavar=("BC_JSONL", "BCR_JSONL"),
                   help="run only the episodes BC solved and BC+R did not in these two JSONLs of the same seed "
                        "(with --driver bcr: where the gate first fired in the episodes recovery lost)")
    p.add_argument("--encoder", default="encoder", help="encoder run under <results>/runs")
    p.add_argument("--density", default=None, help="density run under <results>/runs (default density-<task>)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--tag", default="")
    a = p.parse_args()
    runs, data = a.results / "runs", a.results / "data" / f"{a.task}.hdf5"
    key = "drop_success" if a.task == "pick-and-drop" else "success"
    only = None
    if a.lost is not None:
        bc, bcr = ([json.loads(x) for x in f.read_text().splitlines()] for f in a.lost)
        if [r["seed"] for r in bc] != [r["seed"] for r in bcr]:
            raise SystemExit(f"{a.lost[0]} and {a.lost[1]} ran other episodes: they cannot be paired")
        only = [r["episode"] for r, q in zip(bc, bcr) if r[key] and not q[key]]
    cfg = EvalConfig(task=a.task, policy=runs / f"bc-{a.task}", encoder=runs / a.encoder,
                     density=runs / (a.density or f"density-{a.task}"), condition="nominal",
                     episodes=len(only) if only is not None else a.episodes, seed=a.seed, workers=a.workers)
    eps = rollout.map_episodes(cfg, _episode, (str(data), a.k, a.driver, only), desc=f"gate alarms {a.task} ({a.driver} drives)")
    if a.check is not None:
        ref = {r["seed"]: r for r in map(json.loads, a.check.read_text().splitlines())}
        bad = [e["seed"] for e in eps if e["seed"] not in ref or ref[e["seed"]][key] != e["success"]]
        if bad:
            raise SystemExit(f"{len(bad)} episodes differ from {a.check} (first seeds {bad[:5]}): not the same rollouts")
    steps = [s for e in eps for s in e["steps"]]
    far = np.array([s["path_m"] > FAR for s in steps])
    lr = np.array([s["log_rho"] for s in steps])
    r = {"task": a.task, "seed": a.seed, "driver": a.driver, "k": a.k, "checked_against": str(a.check) if a.check else None,
         "encoder": a.encoder, "density": str(cfg.density), "lost_only": [str(f) for f in a.lost] if a.lost else None,
         "solved": summarise([e for e in eps if e["success"]], a.task),
         "failed": summarise([e for e in eps if not e["success"]], a.task),
         "steps": len(steps), "steps_far_share": float(far.mean()),
         "auroc_far_steps": auroc(lr[~far], lr[far]) if far.any() and (~far).any() else None}
    lines = table(r)
    print("\n".join(lines))
    name = (f"gate-alarms-{a.task}-seed{a.seed}" + (f"-{a.driver}" if a.driver != "bc" else "") + ("-lost" if a.lost else "")
            + (f"-{a.tag}" if a.tag else ""))
    out = Path("benchmarks/results") / name
    write_json(out.with_suffix(".json"), r)
    write_text(out.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {out}.json and .md")


def table(r: dict) -> list[str]:
    who = "BC drives, the gate watches" if r["driver"] == "bc" else "BC+R drives (the gate applied)"
    contact = "the object moved 1 cm" if r["task"] == "push" else "the first grasp"
    drv = "BC" if r["driver"] == "bc" else "BC+R"
    rows = [("episodes", "episodes", "{:.0f}"), ("with an alarm (rho_bar < 0.5)", "with_alarm", "{:.0%}"),
            ("steps in alarm", "alarm_step_share", "{:.1%}"),
            ("tip to the path at alarm steps, median cm", "path_cm_at_alarms_median", "{:.2f}"),
            ("alarm steps with the tip over 2 cm from the path", "path_cm_at_alarms_over_2cm", "{:.0%}"),
            ("tip to the path at the other steps, median cm", "path_cm_elsewhere_median", "{:.2f}"),
            ("encoder's latent error at alarm steps, median cm", "latent_err_cm_at_alarms_median", "{:.2f}"),
            ("encoder's latent error at the other steps, median cm", "latent_err_cm_elsewhere_median", "{:.2f}"),
            ("first alarm, median step", "first_alarm_step_median", "{:.0f}"),
            (f"first alarm after {contact}", "first_alarm_after_contact", "{:.0%}"),
            ("first alarm over the bin, cylinder in hand", "first_alarm_over_bin_holding", "{:.0%}")]
    fmt = lambda d, k, f: "-" if d.get(k) is None else f.format(d[k])
    lines = [f"{r['task']}, nominal, evaluation seed {r['seed']}, {who}; the path: the tips of the {r['k']} "
             "training demonstrations whose object started nearest.", "",
             f"| | episodes {drv} solved | episodes {drv} failed |", "|---|---|---|"]
    lines += [f"| {label} | {fmt(r['solved'], k, f)} | {fmt(r['failed'], k, f)} |" for label, k, f in rows]
    au = "-" if r["auroc_far_steps"] is None else f"{r['auroc_far_steps']:.3f}"
    lines += ["", f"Steps with the tip over {100 * FAR:.0f} cm from the path: {r['steps_far_share']:.1%} of {r['steps']}; "
              f"AUROC of log rho separating the other steps from them: {au}."]
    return lines


if __name__ == "__main__":
    main()
