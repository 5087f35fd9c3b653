"""Where a density run's eps comes from: the held-out steps in the low tail of log rho.

    python benchmarks/eps_tail.py --runs results/runs/density-pick-and-drop results-seed1/runs/density-pick-and-drop-d0-h16 ...

eps is the q-quantile (``calibration.quantile``, 2% in this release) of log rho over the held-out
demonstration latents. Two densities of the same median log rho can get very different eps if
one of them has a heavier low tail. For each run (its encoder and data are the ones its
config.json names) this measures, on its held-out episodes:
- the median, the 2% and 5% quantiles of log rho, and the gap between the median and eps;
- how the tail (the steps below eps) spreads over episodes: how many episodes hold tail steps,
  and the share held by the one and the two episodes with the most;
- which steps the tail holds: open before the first close, closed, open after a release, and
  the steps within two of a gripper change;
- whether the density misread the episode's own o_0 there: log rho at the tail steps under
  the best of eight training first images, minus under its own (above 0: another image explains
  the step better);
- whether the encoder misplaced the step there: the latent error |E(s) - (ee - ee_0)| in cm at
  the tail steps against every step;
- how much one episode moves eps: the q-quantile over the held-out steps with the episode that
  holds the most tail steps left out (a sensitivity figure, not a calibration b2m uses).
Writes ``benchmarks/results/eps-tail.json`` (``--out``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import load_model, read_run_config, write_json
from b2m.train.common import set_threads
from b2m.train.density import eps_tail, fitted_encoder, o0_scores
from b2m.train.encoder import encode_all


def _step_kinds(eps: FlatEpisodes) -> dict[str, np.ndarray]:
    """(N,) masks of the kinds of step the tail is split by."""
    closed = eps.gripper[:, 0].numpy() >= 0.5
    ever = eps.ever_closed()
    change = np.zeros(len(closed), bool)
    for s, n in zip(eps.starts, eps.lengths):
        flips = np.flatnonzero(np.diff(closed[s:s + n].astype(int))) + 1 + s  # first step of each new state
        for f in flips:
            change[max(s, f - 2):min(s + n, f + 3)] = True
    return {"open before the first close": ~closed & ~ever, "closed": closed,
            "open after a release": ~closed & ever, "within 2 steps of a gripper change": change}


def probe(run: Path) -> dict:
    net, run_cfg = load_model(run, "density")
    encoder, _ = load_model(fitted_encoder(run, run_cfg), "encoder")
    data = Path(run_cfg["train"]["data"])
    with open_dataset(data) as ds:
        train, valid = FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid)
    with torch.no_grad():
        z = encode_all(encoder, valid)
    own, swapped = o0_scores(net, valid, z, train)  # (N,), (K, N)
    q = float(run_cfg["calibration"]["quantile"])
    eps = float(np.quantile(own, q))
    tail = own < eps
    ep = valid.episode_of
    per_ep = np.bincount(ep[tail], minlength=len(valid.lengths))
    top = np.sort(per_ep)[::-1]
    err_cm = 100 * np.linalg.norm(z.numpy() - (valid.ee_pos - valid.ee_pos[valid.first_index]), axis=1)
    kinds = _step_kinds(valid)
    tail_summary = eps_tail(own, valid, eps)  # what training records under calibration.tail
    worst = valid.names.index(tail_summary["top_episode"])
    better = swapped.max(0) - own  # nats another first image adds over the episode's own
    return {
        "run": str(run), "data": str(data), "held_out_episodes": int(len(valid.lengths)), "steps": int(len(own)),
        "quantile": q, "eps_log": eps, "eps_log_recorded": float(run_cfg["calibration"]["eps_log"]),
        "median": float(np.median(own)), "q05": float(np.quantile(own, 0.05)),
        "gap_median_minus_eps": float(np.median(own) - eps),
        "tail_steps": int(tail.sum()), "episodes_with_tail_steps": int((per_ep > 0).sum()),
        "tail_share_top1_episode": float(top[0] / tail.sum()), "tail_share_top2_episodes": float(top[:2].sum() / tail.sum()),
        "tail": tail_summary,
        "eps_log_without_top1_episode": float(np.quantile(own[ep != worst], q)),
        "top1_episode": valid.names[worst],
        "tail_steps_per_episode": {valid.names[e]: int(per_ep[e]) for e in np.flatnonzero(per_ep)},
        "kinds": {k: {"tail": int((m & tail).sum()), "all": int(m.sum()),
                      "tail_share": float((m & tail).sum() / tail.sum()), "all_share": float(m.mean())}
                  for k, m in kinds.items()},
        "best_other_o0_minus_own_nats": {"tail_median": float(np.median(better[tail])),
                                         "all_median": float(np.median(better)),
                                         "tail_share_above_0": float((better[tail] > 0).mean()),
                                         "all_share_above_0": float((better > 0).mean())},
        "latent_error_cm": {"tail_median": float(np.median(err_cm[tail])), "all_median": float(np.median(err_cm)),
                            "tail_p90": float(np.quantile(err_cm[tail], 0.9)), "all_p90": float(np.quantile(err_cm, 0.9))},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", nargs="+", type=Path, required=True, help="density run folders")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/eps-tail.json"))
    args = ap.parse_args()
    set_threads()
    rows = []
    for run in args.runs:
        read_run_config(run, "density")  # a clear error before any work for a folder that is not a density run
    for run in args.runs:
        r = probe(run)
        rows.append(r)
        k = r["kinds"]
        print(f"{run}: eps {r['eps_log']:.2f} (recorded {r['eps_log_recorded']:.2f}), median {r['median']:.2f}, "
              f"gap {r['gap_median_minus_eps']:.2f}; tail {r['tail_steps']} steps in {r['episodes_with_tail_steps']}"
              f"/{r['held_out_episodes']} episodes (top 1: {r['tail_share_top1_episode']:.0%}, top 2: "
              f"{r['tail_share_top2_episodes']:.0%}; eps without {r['top1_episode']} {r['eps_log_without_top1_episode']:.2f}); " + ", ".join(f"{n} {v['tail']}/{v['all']}" for n, v in k.items())
              + f"; other o_0 better at {r['best_other_o0_minus_own_nats']['tail_share_above_0']:.0%} of tail steps "
              f"(all {r['best_other_o0_minus_own_nats']['all_share_above_0']:.0%}); latent error tail "
              f"{r['latent_error_cm']['tail_median']:.2f} cm (all {r['latent_error_cm']['all_median']:.2f})")
    write_json(args.out, {"runs": rows})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
