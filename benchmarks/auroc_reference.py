"""How high can the OOD AUROC go on issue 3's probes? Reference densities beside the MDN.

    python benchmarks/auroc_reference.py --results results --task push
    python benchmarks/auroc_reference.py --results results --task pick-and-drop

The probes are those of ``b2m.evaluate.offmanifold.ood_auroc`` (same sampler, seed 0, 2 x
``--probes`` pairs; ``--seed`` draws others): a held-out demonstration state against the same state with the tip moved
5-15 cm. Each pair is scored by

- **the MDN** ``log rho(E(s) | o_0, g)`` of ``--density`` (the figure issue 3 reports);
- **a privileged kernel density on the true tip positions**: the training demonstrations'
  tip positions, with the same gripper state, of the ``K`` training episodes whose object
  started nearest to the probe's (the simulator's ground truth, which no policy sees), under a
  Gaussian kernel of width ``h``;
- **the same kernel density on the encoder's latents**: E of those episodes' frames, scored at
  E of the probe's image. Set beside the one above, it shows how much the encoder's error costs.

K and h are chosen without the probes: by the mean leave-one-episode-out log likelihood of the
training episodes' own frames (each episode scored against its K nearest other training
episodes). The AUROC of every (K, h) on the grid is written too; its maximum is an upper
envelope tuned on the probes, labelled as such.

What it answers: how much of the MDN's AUROC the probes themselves cap (a density that knows
where the object started still rates displaced tips that land near another part of the same
path as demonstrated), how much the encoder's error costs (latent against true-tip reference),
and how much is left to the MDN (the MDN against the latent reference).
Writes ``benchmarks/results/auroc-reference-<task>[-seed<seed>].json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from b2m.data import open_dataset
from b2m.envs import make_env
from b2m.evaluate.offmanifold import auroc, auroc_by_path, place_probe, sample_probe_states
from b2m.models.checkpoint import write_json
from b2m.models.common import as_image_batch
from b2m.recovery import load_recovery

K_GRID = (1, 3, 5, 10, 20, 1000)  # 1000: every training episode
H_GRID_CM = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)


def kde_log(x: np.ndarray, pts: np.ndarray, h: float) -> float:
    """log of the mean isotropic Gaussian kernel of width h at x over pts (N, 3)."""
    e = -0.5 * ((pts - x) ** 2).sum(1) / h**2
    top = e.max()
    return float(top + np.log(np.exp(e - top).mean()) - 1.5 * np.log(2 * np.pi * h**2))


class EpisodeBank:
    """Per training episode: object start (xy), gripper states and the points (tip or latent) of its frames."""

    def __init__(self, starts: np.ndarray, closed: list[np.ndarray], points: list[np.ndarray]) -> None:
        self.starts, self.closed, self.points = starts, closed, points

    def neighbours(self, start_xy: np.ndarray, k: int, exclude: int | None = None) -> np.ndarray:
        d = np.linalg.norm(self.starts - start_xy, axis=1)
        if exclude is not None:
            d[exclude] = np.inf
        return np.argsort(d, kind="stable")[: min(k, len(d) - (exclude is not None))]

    def pool(self, idx: np.ndarray, closed: bool) -> np.ndarray:
        pts = [p[c == closed] for p, c in ((self.points[i], self.closed[i]) for i in idx)]
        pts = [p for p in pts if len(p)]
        return np.concatenate(pts) if pts else np.concatenate([self.points[i] for i in idx])

    def score(self, x: np.ndarray, start_xy: np.ndarray, closed: bool, k: int, h: float, exclude: int | None = None) -> float:
        return kde_log(x, self.pool(self.neighbours(start_xy, k, exclude), closed), h)


def select(bank: EpisodeBank, stride: int = 3) -> tuple[dict[str, float], list[dict]]:
    """(K, h) maximising the leave-one-episode-out log likelihood of the training frames (every ``stride``-th)."""
    rows = []
    for k in K_GRID:
        for h_cm in H_GRID_CM:
            ll = [bank.score(x, bank.starts[i], bool(c), k, h_cm / 100, exclude=i)
                  for i in range(len(bank.points)) for x, c in zip(bank.points[i][::stride], bank.closed[i][::stride])]
            rows.append({"k": k, "h_cm": h_cm, "loo_loglik": float(np.mean(ll))})
    best = max(rows, key=lambda r: r["loo_loglik"])
    return best, rows


def auroc_report(s_in: np.ndarray, s_out: np.ndarray, dist: np.ndarray) -> dict:
    """In all, off the path (>= 5 cm, as ``ood_auroc``) and by distance from it."""
    return {"auroc": auroc(s_in, s_out), "auroc_off_path": auroc(s_in, s_out[dist >= 0.05]),
            "auroc_by_path_distance": auroc_by_path(s_in, s_out, dist)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--task", default="push")
    p.add_argument("--encoder", default="runs/encoder", help="relative to --results")
    p.add_argument("--density", default=None, help="relative to --results (default: runs/density-<task>)")
    p.add_argument("--probes", type=int, default=100, help="half the number of probe pairs, as in bench_method.py")
    p.add_argument("--seed", type=int, default=0, help="probe sampler seed (0: the probes issue 3's AUROC is measured on)")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args()
    torch.set_num_threads(2)
    density = a.density or f"runs/density-{a.task}"
    rec = load_recovery(a.results / a.encoder, a.results / density)
    encoder = rec.encoder  # in eval mode; the latent reference reads the same E as the MDN

    @torch.no_grad()
    def encode(images: np.ndarray) -> np.ndarray:
        return np.concatenate([encoder(as_image_batch(images[i:i + 256], encoder.cfg.image_size)).numpy()
                               for i in range(0, len(images), 256)]).astype(np.float64)

    with open_dataset(a.results / "data" / f"{a.task}.hdf5") as ds:
        train = [ds.episode(n) for n in tqdm(ds.train, desc="train episodes")]
        starts = np.array([ep.object_pos[0, :2] for ep in train], float)
        closed = [ep.gripper[:, 0] >= 0.5 for ep in train]
        # tips relative to the episode's start pose, as E's latents are (E(o_0) = 0)
        banks = {"true tip": EpisodeBank(starts, closed, [(ep.ee_pos - ep.ee_pos[0]).astype(float) for ep in train]),
                 "encoder latent": EpisodeBank(starts, closed, [encode(ep.image) for ep in tqdm(train, desc="encoding")])}
        start_of = {int(ds.episode(n).attrs["seed"]): ds.episode(n) for n in ds.valid}
        pairs = sample_probe_states(ds, 2 * a.probes, np.random.default_rng(a.seed))
        env = make_env(ds.task, **ds.env_kwargs)

    chosen, grids = {}, {}
    for name, bank in banks.items():
        chosen[name], grids[name] = select(bank)
        print(f"{name}: K={chosen[name]['k']}, h={chosen[name]['h_cm']} cm (leave-one-episode-out)")

    scores: dict[str, dict[str, list]] = {m: {"in": [], "out": []} for m in ("mdn", *banks)}
    feats: dict[str, list] = {"in": [], "out": []}
    for st_in, st_out in tqdm(pairs, desc="probes"):
        ep = start_of[st_in.seed]
        start, home = ep.object_pos[0, :2].astype(float), ep.ee_pos[0].astype(float)
        for key, st in (("in", st_in), ("out", st_out)):
            first, obs, info = place_probe(env, st)
            rec.reset(first, ever_closed=st.ever_closed)
            r = rec.assess(obs)
            scores["mdn"][key].append(r["log_rho"])
            feats[key].append((start, st.closed, np.asarray(info["ee_pos"], float) - home, r["z"].astype(float)))
    env.close()
    dist = np.array([b.path_distance for _, b in pairs])

    out = {"task": a.task, "pairs": len(pairs), "probe_seed": a.seed, "density": density, "encoder": a.encoder,
           "mdn": auroc_report(np.array(scores["mdn"]["in"]), np.array(scores["mdn"]["out"]), dist), "references": {}}
    for j, (name, bank) in enumerate(banks.items()):
        def ref_scores(k: int, h: float) -> tuple[np.ndarray, np.ndarray]:
            return tuple(np.array([bank.score(f[2 + j], f[0], f[1], k, h) for f in feats[key]]) for key in ("in", "out"))
        grid = []
        for g in grids[name]:
            s_in, s_out = ref_scores(g["k"], g["h_cm"] / 100)
            grid.append({**g, **auroc_report(s_in, s_out, dist)})
        best = next(g for g in grid if g["k"] == chosen[name]["k"] and g["h_cm"] == chosen[name]["h_cm"])
        envelope = max(grid, key=lambda g: g["auroc"])
        out["references"][name] = {"chosen": best, "best_on_probes": {"k": envelope["k"], "h_cm": envelope["h_cm"],
                                                                    "auroc": envelope["auroc"]}, "grid": grid}
    dest = a.out or Path(f"benchmarks/results/auroc-reference-{a.task}" + (f"-seed{a.seed}" if a.seed else "") + ".json")
    dest.parent.mkdir(parents=True, exist_ok=True)
    write_json(dest, out)
    print(dest)
    print(f"MDN: AUROC {out['mdn']['auroc']:.3f} (off the path {out['mdn']['auroc_off_path']:.3f})")
    for name, r in out["references"].items():
        c = r["chosen"]
        print(f"{name} KDE, K={c['k']}, h={c['h_cm']} cm: AUROC {c['auroc']:.3f} (off the path {c['auroc_off_path']:.3f}); "
              f"best on the probes' grid {r['best_on_probes']['auroc']:.3f} (K={r['best_on_probes']['k']}, "
              f"h={r['best_on_probes']['h_cm']} cm); by cm from the path "
              + ", ".join(f"{b['path_cm']}: {b['auroc']:.3f} ({b['displaced']})" for b in c["auroc_by_path_distance"]))


if __name__ == "__main__":
    main()
