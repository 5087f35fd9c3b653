"""The eps trim rule in closed loop, on evaluation seeds that did not choose it.

    python benchmarks/eps_trim_rule.py --results results results-seed1 --seeds 10 11 12 \
        --out benchmarks/results/eps-trim-rule-amd-avx2

(on 2026-12-25 the first three cells were measured that way; the seed-1 set's nine with ``--results results-seed1
--out benchmarks/results/eps-trim-rule-amd-avx2-seed1``).

The rule, stated on 2026-12-24 from evaluation seeds 7-9 (docs/results.md, "Where eps comes from"):
where training warns that one of two or more held-out episodes holds more than half of the
held-out steps below eps (:func:`b2m.train.density.one_episode_note` on the run's
``calibration.tail``), recalibrate with ``b2m calibrate density RUN --trim-episodes 1``.

For every density run ``<results>/runs/density-<task>*`` whose tail fires the warning, this
- copies the run to ``<results>/eps-rule/runs/<run name>-trim1`` and runs ``b2m calibrate density <copy> --trim-episodes 1``
  (the run itself is left as it is);
- evaluates the task's BC (``<results>/runs/bc-<task>``) alone and behind both runs, 100 episodes
  per evaluation seed, in the cells where stop 49 measured the rule: pick-and-drop perturbed and
  nominal with b2m's gate (``BC+R debounced``: ``--blend tangent --gate-persist 3 --gate-release 3``)
  and perturbed with the paper's method; push nominal with both;
- pools each cell over the seeds, with the Wilson interval, and pairs trimmed against calibrated on
  the same episodes (exact McNemar p).
Eval JSONs go to ``<results>/eps-rule/`` (existing ones are kept); the table to ``--out`` (.json and .md).
A run whose config.json has no ``calibration.tail`` (calibrated before 2026-12-24) is reported and
skipped: ``b2m calibrate density RUN`` records it.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

from b2m.evaluate.rollout import mcnemar_p, wilson
from b2m.models.checkpoint import read_run_config, write_json, write_text
from b2m.train.density import one_episode_note

DEBOUNCED = ("--blend", "tangent", "--gate-persist", "3", "--gate-release", "3")
# (task, condition, row name, flags); None flags: BC alone
CELLS = {
    "pick-and-drop": [("perturbed", "debounced", DEBOUNCED), ("nominal", "debounced", DEBOUNCED),
                      ("perturbed", "paper", ())],
    "push": [("nominal", "debounced", DEBOUNCED), ("nominal", "paper", ())],
}
METRIC = {"pick-and-drop": "drop_success", "push": "success"}  # the JSONL records' flags


def task_of(run: Path) -> str:
    return "pick-and-drop" if run.name.startswith("density-pick-and-drop") else "push"


def flagged_runs(results: Path) -> list[tuple[Path, dict]]:
    out = []
    for run in sorted((results / "runs").glob("density-*")):
        if not (run / "model.safetensors").exists():
            continue
        calib = read_run_config(run, "density").get("calibration", {})
        if "tail" not in calib:
            print(f"{run}: no calibration.tail (calibrated before 2026-12-24); skipped")
            continue
        note = one_episode_note(calib["tail"])
        print(f"{run}: eps {calib['eps_log']:.3f}; " + (note or "no warning"))
        if note:
            out.append((run, calib))
    return out


def trimmed(run: Path, where: Path, b2m: str) -> tuple[Path, dict]:
    copy = where / (run.name + "-trim1")
    if not (copy / "config.json").exists() or "left_out" not in read_run_config(copy, "density")["calibration"]:
        tmp = copy.with_name(f".{copy.name}.tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(run, tmp)
        shutil.rmtree(copy, ignore_errors=True)
        tmp.rename(copy)
        subprocess.run([b2m, "calibrate", "density", str(copy), "--trim-episodes", "1"], check=True)
    return copy, read_run_config(copy, "density")["calibration"]


def evaluate(b2m: str, out: Path, task: str, results: Path, cond: str, seed: int, density: Path | None,
             flags: tuple[str, ...]) -> list[bool]:
    if not out.exists():
        cmd = [b2m, "eval", "--task", task, "--policy", str(results / "runs" / f"bc-{task}"), "--condition", cond,
               "--episodes", "100", "--seed", str(seed), "--out", str(out)]
        if density is not None:
            cmd += ["--encoder", str(results / "runs" / "encoder"), "--density", str(density), *flags]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    key = METRIC[task]
    return [bool(json.loads(line)[key]) for line in out.with_suffix(".jsonl").read_text().splitlines()]


def pooled(wins: list[bool]) -> dict:
    k, n = sum(wins), len(wins)
    lo, hi = wilson(k, n)
    return {"successes": k, "episodes": n, "rate": k / n, "ci95": [lo, hi]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", type=Path, nargs="+", required=True, help="b2m reproduce folders")
    ap.add_argument("--seeds", type=int, nargs="+", default=[10, 11, 12])
    ap.add_argument("--rows", nargs="+", default=["debounced", "paper"], choices=["debounced", "paper"],
                    help="BC+R rows, in this order: 'debounced' (b2m's default gate), 'paper' (the paper's method)")
    ap.add_argument("--b2m", default=".venv/bin/b2m")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/eps-trim-rule"))
    args = ap.parse_args()
    rows, lines = [], ["| density run | eps calibrated -> trimmed (left out) | cell | BC | BC+R calibrated | "
                       "BC+R trimmed | trimmed - calibrated | only calibrated / only trimmed, McNemar p |",
                       "|---|---|---|---|---|---|---|---|"]
    runs = []
    for results in args.results:
        evals = results / "eps-rule"
        (evals / "runs").mkdir(parents=True, exist_ok=True)
        runs += [(results, evals, run, calib, *trimmed(run, evals / "runs", args.b2m))
                 for run, calib in flagged_runs(results)]
    for want in args.rows:  # every run's cells of one row before the next row's
        for results, evals, run, calib, copy, calib_t in runs:
            task = task_of(run)
            for cond, row, flags in CELLS[task]:
                if row != want:
                    continue
                wins: dict[str, list[bool]] = {"bc": [], "calibrated": [], "trimmed": []}
                for s in args.seeds:
                    wins["bc"] += evaluate(args.b2m, evals / f"s{s}-bc-{task}-{cond}.json", task, results, cond, s,
                                           None, ())
                    for kind, den in (("calibrated", run), ("trimmed", copy)):
                        f = evals / f"s{s}-{den.name}-{cond}-{row}.json"
                        wins[kind] += evaluate(args.b2m, f, task, results, cond, s, den, flags)
                only_c = sum(c and not t for c, t in zip(wins["calibrated"], wins["trimmed"]))
                only_t = sum(t and not c for c, t in zip(wins["calibrated"], wins["trimmed"]))
                r = {"run": str(run), "task": task, "condition": cond, "row": row, "seeds": args.seeds,
                     "eps_calibrated": calib["eps_log"], "eps_trimmed": calib_t["eps_log"],
                     "left_out": calib_t["left_out"], "tail": calib["tail"],
                     **{k: pooled(v) for k, v in wins.items()}, "only_calibrated": only_c, "only_trimmed": only_t,
                     "mcnemar_p": mcnemar_p(only_c, only_t)}
                rows.append(r)
                pct = {k: 100 * r[k]["rate"] for k in wins}
                lines.append(
                    f"| {run} | {r['eps_calibrated']:.2f} -> {r['eps_trimmed']:.2f} ({', '.join(r['left_out'])}) | "
                    f"{task} {cond}, {row} | {pct['bc']:.1f} | {pct['calibrated']:.1f} | {pct['trimmed']:.1f} | "
                    f"{pct['trimmed'] - pct['calibrated']:+.1f} | {only_c} / {only_t}, p {r['mcnemar_p']:.2g} |")
                print(lines[-1], flush=True)
                # after every cell, so that a stopped run keeps the cells it finished
                args.out.parent.mkdir(parents=True, exist_ok=True)
                write_json(args.out.with_suffix(".json"), {"seeds": args.seeds, "rows": rows})
                write_text(args.out.with_suffix(".md"), "\n".join(lines) + "\n")
    print(f"wrote {args.out.with_suffix('.json')} and .md")


if __name__ == "__main__":
    main()
