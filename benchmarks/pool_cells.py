"""Pool `b2m eval` JSONs of the same cell over evaluation seeds: successes, episodes, rate and 95% Wilson interval.

    python benchmarks/pool_cells.py --group "BC+R linear, perturbed" results/evals/pick-and-drop-perturbed-BCpR.json \
        results/blend/s1-perturbed-linear.json results/blend/s2-perturbed-linear.json [--group "next label" FILES...]

Each --group starts with its label. `--metric` is the rate to pool ('drop' or 'grasp' for
pick-and-drop, 'complete' for push; 'auto' takes 'drop' if present, else 'complete'). Refuses to pool JSONs whose
evaluation seeds repeat or whose task or condition differ.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from b2m.evaluate.rollout import wilson


def pool(files: list[Path], metric: str) -> dict:
    ks, ns, seeds, first = 0, 0, [], None
    for f in files:
        d = json.loads(Path(f).read_text())
        cfg = d["config"]
        key = (cfg["task"], cfg["condition"])
        if first is not None and key != first:
            raise SystemExit(f"{f}: task/condition {key} differs from the group's {first}")
        first = key
        if cfg["seed"] in seeds:
            raise SystemExit(f"{f}: evaluation seed {cfg['seed']} is already in this group")
        seeds.append(cfg["seed"])
        m = metric if metric != "auto" else ("drop" if "drop" in d["rates"] else "complete")
        if m not in d["rates"]:
            raise SystemExit(f"{f} has no rate {m!r}; it has {', '.join(d['rates'])}")
        ks, ns = ks + d["rates"][m]["successes"], ns + d["episodes"]
    lo, hi = wilson(ks, ns)
    return {"metric": m, "seeds": seeds, "successes": ks, "episodes": ns,
            "rate": ks / ns, "ci95": [lo, hi]}


def main(argv: list[str]) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--metric", default="auto")
    p.add_argument("--group", nargs="+", action="append", required=True, metavar="LABEL FILE",
                   help="a label, then the eval JSONs to pool (repeat --group for more rows)")
    a = p.parse_args(argv)
    for g in a.group:
        if len(g) < 2:
            raise SystemExit(f"each group needs a label and at least one JSON, got {g}")
        r = pool([Path(f) for f in g[1:]], a.metric)
        print(f"{g[0]}: {r['metric']} {r['successes']}/{r['episodes']} = {100 * r['rate']:.1f}% "
              f"[{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}] (seeds {r['seeds']})")


if __name__ == "__main__":
    main(sys.argv[1:])
