"""Look at the push with the object in hand: BC against BC+R side by side, and their traces.

    python benchmarks/carry_push_media.py --results results --magnitude 0.20 --episodes 2
    python benchmarks/carry_push_media.py --results results --quadrant 2    # pushes away from the bin

Re-runs the first ``--episodes`` episodes (not chosen ones) of `benchmarks/carry_push.sh`'s
cells on evaluation seed 0: the authors' push of ``--magnitude`` metres over 35 steps, begun 5
steps after the first grasp with the gripper held closed (`--perturbation.trigger grasp
--perturbation.gripper hold --perturbation.start-step 5`). BC+R uses the paper's linear
blend. Writes ``benchmarks/results/carry-push/episode-<i>-bc-vs-bcr.gif`` (the bar under each
frame is rho_bar; BC's frames are scored with the same encoder and density, though BC has no
gate) and ``traces.png`` (rho_bar and the distance to the demonstrations over time). The
repository keeps ``traces.png`` there and episode 1's GIF as ``docs/carry-push-bc-vs-bcr.gif``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import b2m
from b2m.config import CARRY_PUSH, OTHER_QUADRANT, EvalConfig, PerturbationConfig
from b2m.data import open_dataset
from b2m.evaluate.offmanifold import manifold_points
from b2m.evaluate.rollout import run_episodes, score_recorded
from b2m.viz import plots


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"), help="a `b2m reproduce` folder")
    p.add_argument("--magnitude", type=float, default=0.20, help="push in metres (the authors': 0.10)")
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quadrant", type=int, default=1, choices=(1, 2),
                   help="1: theta ~ U[0, pi/2) (the authors'); 2: U[pi/2, pi), away from the bin along x")
    p.add_argument("--out-dir", type=Path, default=None,
                   help="default: benchmarks/results/carry-push (quadrant 2: carry-push-q2)")
    a = p.parse_args()
    a.out_dir = a.out_dir or Path("benchmarks/results/carry-push" + ("" if a.quadrant == 1 else "-q2"))
    runs = a.results / "runs"
    push = PerturbationConfig(magnitude=a.magnitude, **CARRY_PUSH, **(OTHER_QUADRANT if a.quadrant == 2 else {}))
    base = dict(task="pick-and-drop", policy=runs / "bc-pick-and-drop", condition="perturbed", episodes=a.episodes,
                seed=a.seed, workers=1, perturbation=push, record=a.episodes)
    with open_dataset(a.results / "data" / "pick-and-drop.hdf5") as ds:
        manifold = manifold_points(ds)
    bc = run_episodes(EvalConfig(**base, out=a.out_dir / "media-bc.json"), manifold)
    bcr = run_episodes(EvalConfig(**base, encoder=runs / "encoder", density=runs / "density-pick-and-drop",
                                  out=a.out_dir / "media-bcr.json"), manifold)
    score_recorded(b2m.load_recovery(runs / "encoder", runs / "density-pick-and-drop"), bc)
    a.out_dir.mkdir(parents=True, exist_ok=True)
    for i, (left, right) in enumerate(zip(bc, bcr)):
        path = plots.side_by_side_video(left, right, a.out_dir / f"episode-{i}-bc-vs-bcr.gif")
        print(f"episode {i}: BC drop {left['drop_success']} in {left['length']} steps, "
              f"BC+R drop {right['drop_success']} in {right['length']} steps -> {path}")
    print(plots.traces(bc, bcr, a.out_dir / "traces.png"))


if __name__ == "__main__":
    main()
