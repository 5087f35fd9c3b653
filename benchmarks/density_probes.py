"""Which offline probe of a density run predicts its rescue rate under perturbation?

    python benchmarks/density_probes.py --results results \
        --densities runs/density-pick-and-drop seeds/density-s1 seeds/density-s2 \
                    runs/density-pick-and-drop-short runs/density-pick-and-drop-phases3 \
        --evals evals/<the tables' perturbed BC+R cell>.json seeds/eval-bcr-density-s1-perturbed.json ...

For each density run (paths under ``--results``, on ``<results>/runs/encoder`` unless ``--encoders`` names
each one's encoder run) it measures,
without any rollout of the policy: the valid NLL of its training, how many nats its own o_0 adds to log rho of
the held-out demonstration latents over another episode's o_0 (``o0_gain``), the OOD AUROC of log rho and
recovery alone (the method benchmark's probes: ``--probes`` displaced held-out demonstration
states, seed 0; the AUROC also over the displaced states at least 5 cm from their episode's
whole path), and the same two restricted to open-gripper states, the ones a perturbation
produces. ``--evals`` pairs each density with an existing `b2m eval` JSON of BC+R under
`perturbed` (same order), whose drop rate is printed beside the probes.
Writes ``benchmarks/results/density-probes.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from b2m.data import open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.evaluate.offmanifold import has_open_states, ood_auroc, recovery_alone
from b2m.models.checkpoint import write_json
from b2m.recovery import load_recovery
from b2m.train.density import o0_gain
from b2m.train.encoder import encode_all


def _cm_range(lo: float, hi: float | None) -> str:
    """(2.0, 3.0) -> '2-3'; (5.0, None) -> '5-'."""
    return f"{lo:g}-" + ("" if hi is None else f"{hi:g}")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--task", default="pick-and-drop")
    p.add_argument("--densities", nargs="+", required=True, help="density run folders, relative to --results")
    p.add_argument("--encoders", nargs="*", default=[],
                   help="the encoder run of each density, relative to --results (default: runs/encoder for all)")
    p.add_argument("--evals", nargs="*", default=[], help="perturbed BC+R eval JSONs, relative to --results")
    p.add_argument("--probes", type=int, default=100)
    p.add_argument("--out", type=Path, default=None,
                   help="output JSON (default: benchmarks/results/density-probes.json, -<task> added for other tasks)")
    a = p.parse_args()
    encoders = a.encoders or ["runs/encoder"] * len(a.densities)
    if len(encoders) != len(a.densities):
        raise SystemExit(f"--encoders names {len(encoders)} runs for {len(a.densities)} --densities: give one per density")

    rows = []
    with open_dataset(a.results / "data" / f"{a.task}.hdf5") as ds:
        has_open = has_open_states(ds)
        train, valid = FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid)
        for k, d in enumerate(a.densities):
            rec = load_recovery(a.results / encoders[k], a.results / d)
            m = json.loads((a.results / d / "metrics.json").read_text())
            # an ensemble run (`b2m ensemble`) was not trained: its metrics.json holds its valid NLL only
            ood = ood_auroc(rec, ds, n=2 * a.probes)
            o0 = o0_gain(rec.density, valid, encode_all(rec.encoder, valid), train)
            row = {"density": d, "encoder": encoders[k], "valid_nll": m.get("best_valid", m.get("valid_nll")), "best_step": m.get("best_step"),
                   # nats that its own o_0 adds to log rho over another episode's (b2m.train.density.o0_gain)
                   "o0_gain": o0["o0_gain_nats_median"],
                   "auroc": ood["auroc"],
                   # over the displaced states >= 5 cm from their episode's whole path (see ood_auroc)
                   "auroc_off_path": ood["auroc_off_path"], "displaced_off_path": ood["displaced_off_path"],
                   "auroc_by_path_cm": {_cm_range(*bn["path_cm"]): (bn["auroc"], bn["displaced"])
                                        for bn in ood["auroc_by_path_distance"]},
                   "recovery_alone": recovery_alone(rec, ds, n=a.probes)["success_rate"],
                   # push keeps the gripper closed: no open-gripper states to probe there
                   "auroc_open": ood_auroc(rec, ds, n=2 * a.probes, open_only=True)["auroc"] if has_open else None,
                   "recovery_alone_open": (recovery_alone(rec, ds, n=a.probes, open_only=True)["success_rate"]
                                           if has_open else None)}
            if k < len(a.evals):
                ev = json.loads((a.results / a.evals[k]).read_text())
                row["eval"], row["perturbed_drop"] = a.evals[k], ev["rates"]["drop"]["rate"]
            rows.append(row)
            print(" ".join(f"{key} {v:.3f}" if isinstance(v, float) else f"{key} {v}" for key, v in row.items()), flush=True)
    out = a.out or Path("benchmarks/results/density-probes" + ("" if a.task == "pick-and-drop" else f"-{a.task}") + ".json")
    write_json(out, {"task": a.task, "probes": a.probes, "rows": rows})


if __name__ == "__main__":
    main()
