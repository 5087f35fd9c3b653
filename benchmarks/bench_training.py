"""Issue 3 training-time figure: default training of encoder, BC and density on the default data.

    python benchmarks/bench_training.py --data-dir data --out-dir /tmp/bench-runs
    python benchmarks/bench_training.py --from-log results/run.log   # the same stages, timed by `b2m reproduce`

The reproduce preset `paper` trains with exactly the CLI defaults, so its stage times are the
same measurement.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path


def from_log(path: Path) -> dict[str, float]:
    out = {}
    for m in re.finditer(r"\[done\]\s+train (\S+) in ([\d.]+) s", path.read_text()):
        out[m.group(1)] = float(m.group(2))
    return out


def run_fresh(data: Path, runs: Path) -> dict[str, float]:
    cmds = {
        "encoder": ["train", "encoder", "--data", str(data / "explore.hdf5"), "--out", str(runs / "encoder")],
        "bc-pick-and-drop": ["train", "policy", "--data", str(data / "pick-and-drop.hdf5"), "--out", str(runs / "bc")],
        "density-pick-and-drop": ["train", "density", "--data", str(data / "pick-and-drop.hdf5"),
                                  "--encoder", str(runs / "encoder"), "--out", str(runs / "density")],
    }
    out = {}
    for name, args in cmds.items():
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "b2m.cli", *args, "--overwrite"], check=True, stderr=subprocess.DEVNULL)
        out[name] = time.perf_counter() - t
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--from-log", type=Path)
    p.add_argument("--data-dir", type=Path, default=Path("data"))
    p.add_argument("--out-dir", type=Path, default=Path("/tmp/b2m-bench-runs"))
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/training.json"))
    a = p.parse_args()
    t = from_log(a.from_log) if a.from_log else run_fresh(a.data_dir, a.out_dir)
    core = {k: v for k, v in t.items() if k in ("encoder", "bc-pick-and-drop", "density-pick-and-drop")}
    r = {"seconds": t, "encoder+bc+density (pick-and-drop)": sum(core.values()), "minutes": sum(core.values()) / 60}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(r, indent=2))
    print(json.dumps(r, indent=2))


if __name__ == "__main__":
    main()
