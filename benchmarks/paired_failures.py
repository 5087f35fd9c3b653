"""Two sets of `failure_modes.py` outputs on the same episodes, paired: drops (and grasps) of each, who solved
what, the exact McNemar p, and the episodes that never closed the gripper.

    python benchmarks/paired_failures.py --out benchmarks/results/bc-modes-s7-9-amd-avx2 \\
        --pair "via BC seed 1, nominal=benchmarks/results/failures-bc-pick-and-drop-via-s1-bc-nominal-seed[789]-seed1-models-amd-avx2-via.json::benchmarks/results/failures-bc-pick-and-drop-via-m5-s1-bc-nominal-seed[789]-seed1-models-amd-avx2.json"

Each ``--pair`` is ``LABEL=GLOB_A::GLOB_B``: the files of row A (the reference) and of row B, e.g. the same BC
recipe with the paper's MSE head and with ``--action-modes 5``, on the same evaluation seeds and condition.
Episodes pair up by (evaluation seed, episode index); a pair whose two sides ran other episodes is refused.
Writes ``OUT.json`` and ``OUT.md``.
"""

from __future__ import annotations

import argparse
import glob
import json
from pathlib import Path

from b2m.evaluate.rollout import mcnemar_p, wilson
from b2m.models.checkpoint import write_json, write_text


def episodes(pattern: str) -> tuple[list[str], dict[tuple[int, int], dict]]:
    files = sorted(glob.glob(pattern))
    if not files:
        raise SystemExit(f"paired_failures.py: no file matches {pattern}")
    out: dict[tuple[int, int], dict] = {}
    for f in files:
        d = json.loads(Path(f).read_text())
        out.update({(int(d["seed"]), int(e["episode"])): e for e in d["episodes"]})
    return files, out


def compare(label: str, pattern_a: str, pattern_b: str) -> dict:
    files_a, a = episodes(pattern_a)
    files_b, b = episodes(pattern_b)
    if a.keys() != b.keys():
        raise SystemExit(f"paired_failures.py: {label!r}: the two rows ran other episodes "
                         f"({len(a)} against {len(b)}; {len(a.keys() ^ b.keys())} unpaired)")
    row: dict = {"label": label, "episodes": len(a), "files_a": files_a, "files_b": files_b}
    for key in ("drop", "grasp"):
        only_a = sum(a[k][key] and not b[k][key] for k in a)
        only_b = sum(b[k][key] and not a[k][key] for k in a)
        n_a, n_b = sum(bool(e[key]) for e in a.values()), sum(bool(e[key]) for e in b.values())
        row[key] = {"a": n_a, "b": n_b, "a_ci": wilson(n_a, len(a)), "b_ci": wilson(n_b, len(a)),
                    "only_a": only_a, "only_b": only_b, "mcnemar_p": mcnemar_p(only_a, only_b)}
    row["never_closed"] = {"a": sum(e["first_close_step"] is None for e in a.values()),
                           "b": sum(e["first_close_step"] is None for e in b.values())}
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pair", action="append", required=True, metavar="LABEL=GLOB_A::GLOB_B")
    p.add_argument("--out", required=True, help="output stem: OUT.json and OUT.md")
    p.add_argument("--names", default="A,B", help="the two rows' names in the table's header (default: A,B)")
    a = p.parse_args()
    name_a, name_b = a.names.split(",")
    rows = []
    for spec in a.pair:
        label, sep, rest = spec.partition("=")
        pattern_a, sep2, pattern_b = rest.partition("::")
        if not (sep and sep2):
            raise SystemExit(f"paired_failures.py: --pair {spec!r}: expected LABEL=GLOB_A::GLOB_B")
        rows.append(compare(label, pattern_a, pattern_b))
    lines = [f"| cell | episodes | drop %, {name_a} | drop %, {name_b} | only {name_a} / only {name_b} (McNemar p) "
             f"| grasp %, {name_a} | grasp %, {name_b} | never closed, {name_a} / {name_b} |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        n, d, g = r["episodes"], r["drop"], r["grasp"]
        lines.append(f"| {r['label']} | {n} | {100 * d['a'] / n:.1f} | {100 * d['b'] / n:.1f} | "
                     f"{d['only_a']} / {d['only_b']} (p {d['mcnemar_p']:.2g}) | {100 * g['a'] / n:.1f} | "
                     f"{100 * g['b'] / n:.1f} | {r['never_closed']['a']} / {r['never_closed']['b']} |")
    write_json(Path(f"{a.out}.json"), {"names": [name_a, name_b], "rows": rows})
    write_text(Path(f"{a.out}.md"), "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
