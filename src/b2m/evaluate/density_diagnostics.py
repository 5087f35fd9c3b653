"""``b2m diagnose density``: what a trained density has learned, measured without rolling out a policy.

On the held-out episodes of the demonstrations it was fitted to:
- the valid NLL of ``E(o_t)`` and the quantiles of ``log rho``, with the gate's eps recomputed there;
- how many nats its own o_0 adds to ``log rho`` over another episode's first image
  (:func:`b2m.train.density.o0_gain`): about 0 means it ignores where the object stands;
- the channels of its o_0 trunk (five convs, then the first FC) that never fire on any first image
  of the data, and how much the FC's output varies over those images;

and, for a dataset of one of b2m's tasks, with states rebuilt in the env (the method benchmark's probes,
:mod:`b2m.evaluate.offmanifold`): the OOD AUROC of ``log rho`` against states displaced 5-15 cm, and recovery
alone (pi_R, BC off) from displaced states. Writes ``diagnostics.json``, ``log_rho.png`` (held-out ``log rho``
given the own and another episode's o_0; the probes' in and displaced ``log rho``) and, for b2m's tasks,
``density_slice.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from b2m.config import DiagnoseDensityConfig
from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.envs import TASKS
from b2m.evaluate.offmanifold import probe_log_rho, recovery_alone, summarise_probes
from b2m.models.checkpoint import read_run_config, write_json
from b2m.models.density import DensityEnsemble, DensityNet
from b2m.recovery import load_recovery
from b2m.train.common import check_run_data, run_data_path, set_threads
from b2m.train.density import check_demos, eps_tail, fitted_encoder, one_episode_note, o0_scores, summarise_o0
from b2m.train.diagnostics import ChannelWatch
from b2m.train.encoder import encode_all
from b2m.viz import plots


@torch.no_grad()
def trunk_stats(net: DensityNet, o0: torch.Tensor, chunk: int = 256) -> dict[str, Any]:
    """The o_0 trunk of ``net`` on first images ``o0`` (M, 3, H, W) in [0, 1]: for each ReLU (the five convs',
    then the first FC's) ``dead``, how many channels never fire, ``std`` of its output and ``channels``; and
    ``fc1_std_over_o0``, the first FC's per-unit standard deviation over the images, averaged over its units.

    Everything the mixture knows of o_0 passes through that FC: if its output hardly changes from one first
    image to the next, the density cannot tell the episodes apart, whatever its decoder reconstructs.
    """
    relus = [m for m in net.trunk if isinstance(m, nn.ReLU)]
    hs = []
    with ChannelWatch(relus + [net.fc1], rectify=(net.fc1,)) as watch:
        for s in range(0, len(o0), chunk):
            fmap = net.features(o0[s:s + chunk].contiguous(memory_format=torch.channels_last)).float()  # (B, C, s, s)
            hs.append(F.relu(net.fc1(torch.flatten(fmap, 1))))  # (B, hidden)
    h = torch.cat(hs)
    channels = [m.out_channels for m in net.trunk if isinstance(m, nn.Conv2d)] + [net.cfg.hidden]
    return {**watch.stats(), "channels": channels,
            "fc1_std_over_o0": float(h.std(0).mean()) if len(h) > 1 else 0.0, "first_images": int(len(o0))}


def _quantiles(x: np.ndarray) -> dict[str, float]:
    return {f"q{q:02d}": float(np.percentile(x, q)) for q in (2, 5, 50, 95)}


def diagnose_density(run: Path, data: Path | None = None, encoder: Path | None = None, out: Path | None = None,
                     probes: int = 100, seed: int = 0) -> dict[str, Any]:
    set_threads()
    run = Path(run)
    run_cfg = read_run_config(run, "density")
    enc_path = fitted_encoder(run, run_cfg, encoder)
    rec = load_recovery(enc_path, run)
    net = rec.density
    trained = run_cfg.get("train", {})
    data = run_data_path(run, trained, data)
    out = Path(out or run)
    calib = run_cfg.get("calibration", {})
    with open_dataset(data) as ds:
        check_run_data(run, trained, ds, data)
        check_demos(ds, data, net.cfg.image_size, str(run))
        if not ds.valid:
            raise ValueError(f"{data}: has no held-out (valid) episodes to measure the density on; "
                             "collect demonstrations with a valid split (`b2m collect demos --valid-fraction`)")
        train, valid = FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid)
        task = ds.task
        out.mkdir(parents=True, exist_ok=True)  # only once the data is known to be usable
        z_valid = encode_all(rec.encoder, valid)
        # log rho of every held-out step given its own o_0 (the valid NLL's), and given other episodes' first images
        own, swapped = o0_scores(net, valid, z_valid, train)
        first = torch.cat([train.to_float(torch.as_tensor(train.starts)), valid.to_float(torch.as_tensor(valid.starts))])
        members = list(net.members) if isinstance(net, DensityEnsemble) else [net]
        result: dict[str, Any] = {
            "run": str(run), "data": str(data), "encoder": str(enc_path), "task": task,
            "held_out": {"episodes": len(valid.lengths), "steps": int(valid.lengths.sum())},
            "valid_nll": -float(own.mean()),
            "log_rho_valid": _quantiles(own),
            "calibration": calib,
            # eps at the run's own quantile, on these held-out episodes: equal to the stored one on the training data
            "eps_here": float(np.quantile(own, calib["quantile"])) if "quantile" in calib else None,
            "o0": summarise_o0(own, swapped),
            "trunk": [trunk_stats(m, first) for m in members],
        }
        if result["eps_here"] is not None:  # which held-out episodes hold the steps below it (also for older runs)
            result["eps_tail_here"] = eps_tail(own, valid, result["eps_here"])
        probe_in = None
        if probes and task in TASKS:
            pairs, inside, outside = probe_log_rho(rec, ds, 2 * probes, seed, desc="OOD probes")
            result["ood"] = summarise_probes(pairs, inside, outside)
            result["recovery_alone"] = recovery_alone(rec, ds, probes, seed=seed, desc="recovery alone")
            probe_in = (inside, outside, result["ood"]["auroc"])
            result["plots"] = {"density_slice": str(plots.demo_density_slice(rec, ds, out / "density_slice.png"))}
        else:
            result["ood"] = result["recovery_alone"] = None
            result["plots"] = {}
            result["probes_skipped"] = ("--probes 0" if not probes else
                                        f"task {task!r} is not one of b2m's ({', '.join(TASKS)}): no env to rebuild states in")
    result["plots"]["log_rho"] = str(plots.log_rho_histograms(out / "log_rho.png", own, swapped, calib.get("eps_log"),
                                                              probe_in))
    write_json(out / "diagnostics.json", result)
    return result


def summary(r: dict[str, Any]) -> str:
    o0, t = r["o0"], r["trunk"]
    lines = [f"density {r['run']} on {r['data']} ({r['held_out']['steps']} held-out steps, "
             f"{r['held_out']['episodes']} episodes):",
             f"  valid NLL {r['valid_nll']:.3f}; log rho median {r['log_rho_valid']['q50']:.2f}"
             + (f"; eps {r['calibration']['eps_log']:.3f} at q = {r['calibration']['quantile']} "
                f"({r['eps_here']:.3f} on this data)" if r["eps_here"] is not None else ""),
             f"  reads o_0: {o0['o0_gain_nats_median']:+.2f} nats over another episode's first image "
             f"(lower with the other image for {o0['swapped_lower']:.0%} of pairs; about 0: it ignores o_0)"]
    if note := one_episode_note(r.get("eps_tail_here")):
        lines.append(f"  {note}")
    for k, m in enumerate(t):
        who = f"member {k} " if len(t) > 1 else ""
        lines.append(f"  {who}trunk dead channels {m['dead']} of {m['channels']}; first FC's std over the "
                     f"{m['first_images']} first images {m['fc1_std_over_o0']:.4f}")
    if r["ood"] is not None:
        a = r["recovery_alone"]
        lines.append(f"  OOD AUROC {r['ood']['auroc']:.3f} over {r['ood']['pairs']} pairs; recovery alone "
                     f"{a['success_rate']:.0%} within {a['radius_m'] * 100:g} cm after {a['steps']} steps")
    else:
        lines.append(f"  env probes skipped: {r['probes_skipped']}")
    lines.append("  wrote " + ", ".join([str(Path(r["plots"]["log_rho"]).with_name("diagnostics.json")),
                                         *r["plots"].values()]))
    return "\n".join(lines)


def run(cfg: DiagnoseDensityConfig) -> dict[str, Any]:
    r = diagnose_density(cfg.run, cfg.data, cfg.encoder, cfg.out, cfg.probes, cfg.seed)
    print(summary(r))
    return r
