"""``b2m score``: log rho and rho_bar at every step of a dataset, without acting.

An OOD monitor for episodes that were logged elsewhere (a real robot, another policy): each
step is scored under rho(. | o_0, g) with o_0 its episode's first image and g its gripper
state, exactly as :meth:`b2m.recovery.Recovery.assess` would score it online, but batched.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

from b2m.config import ScoreConfig
from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import read_run_config, write_json
from b2m.recovery import GateConfig, load_recovery
from b2m.train.density import log_rho
from b2m.train.encoder import encode_all


def score(cfg: ScoreConfig) -> dict[str, Any]:
    if Path(cfg.out).is_file():
        raise ValueError(f"{cfg.out}: is a file; --out names the folder for scores.json and log_rho.png")
    rec = load_recovery(cfg.encoder, cfg.density, gate=GateConfig(eps=cfg.eps, tau=cfg.tau, persist=cfg.gate_persist,
                                                                       hysteresis=cfg.gate_hysteresis,
                                                                       release=cfg.gate_release))
    with open_dataset(cfg.data) as ds:
        if ds.image_shape[0] != rec.image_size:
            raise ValueError(f"{cfg.data}: {ds.image_shape[0]} px images, but {cfg.encoder} expects "
                             f"{rec.image_size} px; score data of the size the models were trained on")
        flat = FlatEpisodes.load(ds, ds.episodes)
        attrs = {n: ds.attrs(n) for n in ds.episodes}
        fitted_to = read_run_config(cfg.density, "density").get("train", {}).get("task")
        held = "exploration episodes" if ds.kind == "explore" else f"{ds.task!r} episodes"
        if fitted_to is not None and (ds.kind == "explore" or ds.task != fitted_to):  # allowed (an OOD test), but said
            print(f"note: {cfg.data} holds {held}, but the density models {fitted_to!r} demonstrations: their "
                  "steps are scored as states of that task", file=sys.stderr)
    lr = log_rho(rec.density, flat, encode_all(rec.encoder, flat))  # (N,)
    rb = np.concatenate([rec.gate.over_episode(lr[s:s + n]) for s, n in zip(flat.starts, flat.lengths)])
    episodes = []
    for name, s, n in zip(flat.names, flat.starts, flat.lengths):
        l, r = lr[s:s + n], rb[s:s + n]
        ood = np.flatnonzero(r < 0.5)
        episodes.append({"name": name, "length": int(n), "success": attrs[name].get("success"),
                         "log_rho_min": float(l.min()), "log_rho_median": float(np.median(l)),
                         "ood_fraction": float(len(ood) / n), "first_ood_step": int(ood[0]) if len(ood) else None,
                         "log_rho": [round(float(v), 4) for v in l], "rho_bar": [round(float(v), 4) for v in r]})
    summary = {"data": str(cfg.data), "encoder": str(cfg.encoder), "density": str(cfg.density),
               "gate": {"eps": rec.gate.eps, "tau": rec.gate.tau, "persist": rec.gate.persist,
                        "hysteresis": rec.gate.hysteresis, "release": rec.gate.release},
               "episodes": len(episodes), "steps": int(len(lr)),
               "ood_step_fraction": float((rb < 0.5).mean()),
               "episodes_with_ood_steps": sum(e["first_ood_step"] is not None for e in episodes)}
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "scores.json", {**summary, "per_episode": episodes})
    if cfg.plot_episodes:
        from b2m.viz.plots import log_rho_over_time

        log_rho_over_time(episodes[:cfg.plot_episodes], rec.gate.eps, lr, out / "log_rho.png")
    return summary


def run(cfg: ScoreConfig) -> dict[str, Any]:
    summary = score(cfg)
    print(f"{summary['steps']} steps of {summary['episodes']} episodes: {100 * summary['ood_step_fraction']:.1f}% "
          f"of steps have rho_bar < 0.5, in {summary['episodes_with_ood_steps']} episodes "
          f"(eps {summary['gate']['eps']:.3f}, tau {summary['gate']['tau']})")
    print(f"wrote {Path(cfg.out) / 'scores.json'}" + (f" and {Path(cfg.out) / 'log_rho.png'}" if cfg.plot_episodes else ""))
    return summary
