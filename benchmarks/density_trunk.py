"""Why some densities ignore o_0: the channels of their o_0 trunk that never fire, beside what they do.

    python benchmarks/density_trunk.py --results results --table benchmarks/results/density-seed-table.json

For every density of ``--table`` (`benchmarks/density_seed_table.py`'s JSON: the pick-and-drop density seeds on
the shipped encoder, their push densities, their cells and how often their gate fell at nominal) it runs
`b2m diagnose density` without env probes (``diagnose_density(..., probes=0)``) on the run's own data, and
prints per density: how much it reads o_0, the dead channels of each trunk layer (five convs, then the first
FC, whose 16 units carry all it knows of o_0), the first FC's standard deviation over the dataset's first
images, and, from the table, the perturbed drop rate and the share of nominal episodes whose gate fell;
then Spearman rank correlations over the single densities. Writes ``benchmarks/results/density-trunk.json``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from density_seed_table import spearman

from b2m.evaluate.density_diagnostics import diagnose_density
from b2m.models.checkpoint import write_json


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--results", type=Path, default=Path("results"))
    p.add_argument("--table", type=Path, default=Path("benchmarks/results/density-seed-table.json"))
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/density-trunk.json"))
    a = p.parse_args()
    table = json.loads(a.table.read_text())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in table["rows"]:
            if r["density"].endswith("top3"):
                continue  # an ensemble: its members are rows of their own
            row = {"density": r["density"], "perturbed": r["rates"]["linear"]["perturbed"],
                   "perturbed_tangent": r["rates"]["tangent"]["perturbed"],
                   "push_complete": r["rates"]["linear"]["push"], "nominal_gate_fell_pct": r["nominal_gate_fell_pct"]}
            for task, probes in (("pick-and-drop", r["probes"]), ("push", r.get("push_probes"))):
                if not probes:
                    continue
                d = diagnose_density(a.results / probes["density"], out=Path(tmp) / task, probes=0)
                t = d["trunk"][0]
                row[task] = {"run": probes["density"], "valid_nll": d["valid_nll"],
                             "o0_gain": d["o0"]["o0_gain_nats_median"], "dead": t["dead"], "channels": t["channels"],
                             "fc1_alive": t["channels"][-1] - t["dead"][-1], "fc1_std_over_o0": t["fc1_std_over_o0"]}
                print(f"{probes['density']:<40} reads o_0 {row[task]['o0_gain']:+.2f}  dead {t['dead']} of "
                      f"{t['channels']}  fc1 std over o_0 {t['fc1_std_over_o0']:.4f}"
                      + (f"  perturbed {row['perturbed']:.1f}% (tangent {row['perturbed_tangent']:.1f}%), nominal gate "
                         f"fell {row['nominal_gate_fell_pct']:.1f}%" if task == "pick-and-drop" else
                         f"  push {row['push_complete']:.1f}%"), flush=True)
            rows.append(row)
    pd = [r["pick-and-drop"] for r in rows]
    series = {"reads o_0": [x["o0_gain"] for x in pd], "fc1 alive": [x["fc1_alive"] for x in pd],
              "fc1 std over o_0": [x["fc1_std_over_o0"] for x in pd],
              "dead conv channels": [sum(x["dead"][:-1]) for x in pd],
              "perturbed": [r["perturbed"] for r in rows], "perturbed tangent": [r["perturbed_tangent"] for r in rows],
              "nominal gate fell": [r["nominal_gate_fell_pct"] for r in rows]}
    pairs = [(x, y) for x in ("fc1 alive", "fc1 std over o_0", "dead conv channels")
             for y in ("reads o_0", "perturbed", "perturbed tangent", "nominal gate fell")]
    corr = {f"{x} ~ {y}": spearman(series[x], series[y]) for x, y in pairs}
    print(f"Spearman over the {len(rows)} pick-and-drop densities: " + "; ".join(f"{k} {v:+.2f}" for k, v in corr.items()))
    if all("push" in r for r in rows):
        pc = {f"push {x} ~ push complete": spearman([r["push"][k] for r in rows], [r["push_complete"] for r in rows])
              for x, k in (("fc1 alive", "fc1_alive"), ("fc1 std over o_0", "fc1_std_over_o0"), ("reads o_0", "o0_gain"))}
        print("Spearman over their push densities: " + "; ".join(f"{k} {v:+.2f}" for k, v in pc.items()))
        corr.update(pc)
    write_json(a.out, {"table": str(a.table), "rows": rows, "spearman": corr})


if __name__ == "__main__":
    main()
