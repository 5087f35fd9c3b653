"""The density seeds of `benchmarks/density_warmup.sh` side by side: probes, the gate at nominal, and closed loop.

    python benchmarks/density_seed_table.py --results results --seeds 3 4 \
        --probes benchmarks/results/density-warmup-pick-and-drop.json benchmarks/results/density-seeds34-pick-and-drop.json \
        --push-probes benchmarks/results/density-warmup-push.json benchmarks/results/density-seeds34-push.json

One row per pick-and-drop density run found (the reproduction's own, ``density-pick-and-drop``, whose cells are
`benchmarks/blend_variants.sh`'s in ``<results>/blend``; ``-dD[-wW]`` and the ``top3`` ensemble in
``<results>/density-warmup``): its kept step, valid NLL, how much it reads o_0 (``o0_gain``), OOD AUROC and
recovery alone (from the ``--probes`` JSONs of `benchmarks/density_probes.py`), the share of nominal episodes in
which the gate fell below 0.5 at least once (from the eval JSONLs: false alarms, where BC alone solves almost
all), then drop % with the paper's blend (the tangent blend in brackets) in the four pick-and-drop cells, and
push with the push density of the same seed (its o_0 reading and AUROC in brackets), pooled over ``--seeds``.
Prints a markdown table and writes ``benchmarks/results/density-seed-table.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from b2m.models.checkpoint import write_json

# cell -> (file stem of blend_variants.sh, BC run and condition of density_warmup.sh)
CELLS = {"nominal": ("nominal", "bc-pick-and-drop-nominal"), "perturbed": ("perturbed", "bc-pick-and-drop-perturbed"),
         "shifted-nominal": ("shifted-nominal", "bc-pick-and-drop-shift1-nominal"),
         "shifted-perturbed": ("shifted-perturbed", "bc-pick-and-drop-shift1-perturbed"),
         "push": ("push", "bc-push-nominal")}
ROWS = ["", "-d0-w200", "-d1", "-d1-w200", "-d2", "-d2-w200", "-d3", "-d4", "-d0-4-top3", "-d0-h64", "-d1-h64", "-d2-h64", "-d3-h64", "-d4-h64"]


def cell_files(results: Path, row: str, cell: str, seed: int, blend: str) -> Path:
    stem, warm = CELLS[cell]
    if row == "":
        return results / "blend" / f"s{seed}-{stem}-{blend}.json"
    tag = "-" + blend if blend != "linear" else ""
    if row == "-d0-4-top3":
        return results / "density-warmup" / f"s{seed}-{warm}-top3{tag}.json"
    d, *w = row[1:].split("-")
    if w and w[0].startswith("h"):  # `benchmarks/density_hidden.sh`'s
        return results / "density-hidden" / f"s{seed}-{warm}-{d}-{w[0]}{tag}.json"
    return results / "density-warmup" / f"s{seed}-{warm}-{d}-{w[0] if w else 'w0'}{tag}.json"


def pooled(files: list[Path]) -> float | None:
    if not all(f.exists() for f in files):
        return None
    k = n = 0
    for f in files:
        d = json.loads(f.read_text())
        r = d["rates"]["drop" if "drop" in d["rates"] else "complete"]
        k, n = k + r["successes"], n + d["episodes"]
    return 100 * k / n


def probe_rows(paths: list[Path], task: str) -> dict[str, dict]:
    """Rows of `benchmarks/density_probes.py` JSONs, or of `b2m diagnose density`'s diagnostics.json (one density each)."""
    out = {}
    for p in paths:
        d = json.loads(p.read_text())
        if "rows" not in d:  # diagnostics.json
            run = Path(d["run"])
            m = json.loads((run / "metrics.json").read_text()) if (run / "metrics.json").exists() else {}
            d = {"rows": [{"density": run.name, "valid_nll": d["valid_nll"], "best_step": m.get("best_step"),
                           "o0_gain": d["o0"]["o0_gain_nats_median"], "auroc": d["ood"]["auroc"],
                           "recovery_alone": d["recovery_alone"]["success_rate"]}]}
        for r in d["rows"]:
            out[r["density"].split("/")[-1][len(f"density-{task}"):]] = r
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", type=Path, default=Path("results"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4])
    ap.add_argument("--probes", type=Path, nargs="+", required=True)
    ap.add_argument("--push-probes", type=Path, nargs="+", required=True)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/density-seed-table.json"))
    a = ap.parse_args()
    pd, pu = probe_rows(a.probes, "pick-and-drop"), probe_rows(a.push_probes, "push")
    rows = []
    print("| density | kept step | valid NLL | reads o_0 (nats) | AUROC; recovery alone | gate below 0.5 at nominal | "
          "nominal | perturbed | shifted nominal | shifted + perturbed | push (push density: o_0; AUROC) | sum |")
    print("|" + "---|" * 12)
    for row in ROWS:
        if not all(cell_files(a.results, row, "nominal", s, "linear").exists() for s in a.seeds):
            continue
        rates = {b: {c: pooled([cell_files(a.results, row, c, s, b) for s in a.seeds]) for c in CELLS}
                 for b in ("linear", "tangent")}
        nominal = [json.loads(line) for s in a.seeds
                   for line in cell_files(a.results, row, "nominal", s, "linear").with_suffix(".jsonl").read_text().splitlines()]
        fell = 100 * float(np.mean([e["rho_bar_min"] < 0.5 for e in nominal]))
        p, q = pd.get(row), pu.get(row)
        rows.append({"density": f"density-pick-and-drop{row}", "rates": rates, "nominal_gate_fell_pct": fell,
                     "probes": p, "push_probes": q})

        def two(c):
            lin, tan = rates["linear"][c], rates["tangent"][c]
            return ("-" if lin is None else f"{lin:.1f}") + (f" ({tan:.1f})" if tan is not None else "")
        sums = {b: sum(v.values()) if None not in v.values() else None for b, v in rates.items()}
        probe = (f"{p['best_step']} | {p['valid_nll']:.3f} | {p['o0_gain']:+.2f} | {p['auroc']:.3f}; "
                 f"{100 * p['recovery_alone']:.0f}%" if p else "- | - | - | -")
        push = f" ({q['o0_gain']:+.2f}; {q['auroc']:.3f})" if q else ""
        total = ("-" if sums["linear"] is None else f"{sums['linear']:.1f}") + (f" ({sums['tangent']:.1f})" if sums["tangent"] is not None else "")
        print(f"| {row or 'shipped (seed 0)'} | {probe} | {fell:.1f}% | " + " | ".join(two(c) for c in list(CELLS)[:4])
              + f" | {two('push')}{push} | {total} |")
    # means over groups of rows: every seed without warmup, and seeds 0-2 without and with it (the warmup's control)
    means = {}
    for name, group in (("seeds 0-4, no warmup", ["", "-d1", "-d2", "-d3", "-d4"]), ("seeds 0-2, no warmup", ["", "-d1", "-d2"]),
                        ("seeds 0-2, warmup 200", ["-d0-w200", "-d1-w200", "-d2-w200"]),
                        ("seeds 0-2, hidden 64", ["-d0-h64", "-d1-h64", "-d2-h64"]),
                        ("seeds 0-4, hidden 64", ["-d0-h64", "-d1-h64", "-d2-h64", "-d3-h64", "-d4-h64"])):
        got = [r for r in rows if r["density"][len("density-pick-and-drop"):] in group]
        if len(got) != len(group):
            continue
        means[name] = {b: {c: None if any(r["rates"][b][c] is None for r in got)
                           else float(np.mean([r["rates"][b][c] for r in got])) for c in CELLS} for b in ("linear", "tangent")}
        m = means[name]

        def both(lin, tan):
            return f"{lin:.1f}" + (f" ({tan:.1f})" if tan is not None else "")
        tangent_sum = None if None in m["tangent"].values() else sum(m["tangent"].values())
        print(f"| mean of {name} | | | | | | " + " | ".join(both(m["linear"][c], m["tangent"][c]) for c in CELLS)
              + f" | {both(sum(m['linear'].values()), tangent_sum)} |")
    # rank correlations over the single densities (the ensemble has no probes row)
    single = [r for r in rows if r["probes"]]
    series = {"reads o_0": [r["probes"]["o0_gain"] for r in single], "valid NLL": [r["probes"]["valid_nll"] for r in single],
              "AUROC": [r["probes"]["auroc"] for r in single], "gate fell at nominal": [r["nominal_gate_fell_pct"] for r in single],
              "nominal": [r["rates"]["linear"]["nominal"] for r in single],
              "perturbed": [r["rates"]["linear"]["perturbed"] for r in single]}
    pairs = [("reads o_0", "gate fell at nominal"), ("gate fell at nominal", "nominal"), ("reads o_0", "perturbed"),
             ("AUROC", "perturbed"), ("valid NLL", "perturbed")]
    corr = {f"{x} ~ {y}": spearman(series[x], series[y]) for x, y in pairs}
    print(f"Spearman rank correlations over the {len(single)} single densities (the paper's blend): "
          + "; ".join(f"{k} {v:+.2f}" for k, v in corr.items()))
    write_json(a.out, {"seeds": a.seeds, "rows": rows, "means": means, "spearman": corr})


def spearman(x: list[float], y: list[float]) -> float:
    """Rank correlation (ties share their mean rank)."""
    def ranks(v):
        v = np.asarray(v, float)
        r = np.empty(len(v))
        r[np.argsort(v, kind="stable")] = np.arange(len(v))
        for u in np.unique(v):  # ties
            r[v == u] = r[v == u].mean()
        return r
    return float(np.corrcoef(ranks(x), ranks(y))[0, 1])


if __name__ == "__main__":
    main()
