"""The learned-vs-scripted table of docs/results/rl: mean ± sd of f2 (%) per policy, from the
``summary.json`` of ``csc evaluate`` runs (one per config and segregation setting).

Usage::

    python benchmarks/rl_table.py --out docs/results/rl/table.md \\
        "small, segregated=docs/results/rl/eval_small_seg" "small, not segregated=..." ...
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("columns", nargs="+", metavar="LABEL=FOLDER[+FOLDER...]",
                    help="a column: its label and the csc evaluate output folder(s)")
    ap.add_argument("--out", required=True, help="markdown file written")
    ap.add_argument("--rename", action="append", default=[], metavar="SPEC=LABEL",
                    help="show policy SPEC (e.g. a long benchmarl:PATH) as LABEL")
    args = ap.parse_args(argv)

    from csc_env.io import write_text

    cols, policies = [], []
    for spec in args.columns:
        label, sep, folder = spec.partition("=")
        if not sep:
            raise SystemExit(f"{spec!r}: expected LABEL=FOLDER")
        rows, worlds = {}, set()
        for f in folder.split("+"):  # several csc evaluate folders on the same worlds
            doc = json.loads((Path(f) / "summary.json").read_text())
            rows.update({r["policy"]: r for r in doc["summary"]})
            worlds.add(tuple(doc["world_seeds"]))
        if len(worlds) != 1:
            raise SystemExit(f"{spec!r}: the folders flew different worlds")
        cols.append((label, rows, len(worlds.pop())))
        policies += [p for p in rows if p not in policies]
    names = dict(r.split("=", 1) for r in args.rename)
    best = {label: max(r["f2_mean"] for r in rows.values()) for label, rows, _ in cols}
    lines = ["| policy | " + " | ".join(f"{label} ({n} worlds)" for label, _, n in cols) + " |",
             "|---|" + "---:|" * len(cols)]
    for p in policies:
        cells = []
        for label, rows, _ in cols:
            r = rows.get(p)
            if r is None:
                cells.append("–")  # not flown
                continue
            s = f"{100 * r['f2_mean']:.1f} ± {100 * r['f2_sd']:.1f}"
            cells.append(f"**{s}**" if r["f2_mean"] == best[label] else s)
        lines.append(f"| `{names.get(p, p)}` | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    write_text(args.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
