"""The learned-vs-scripted table of docs/results/rl: mean ± sd of f2 (%) per policy, from the
``summary.json`` of ``csc evaluate`` runs (one per config and segregation setting).

A ``--group LABEL=PATTERN`` row pools several training seeds of one algorithm: the policies
whose spec matches ``PATTERN`` (``fnmatch``, e.g. ``benchmarl:*/mappo_small_s*``) in a column
give one cell, the mean over seeds ± the sd over seeds (ddof 1) of each seed's mean f2 on that
column's worlds, with the number of seeds; those policies get no row of their own. A column with
no matching policy shows ``–``.

Usage::

    python benchmarks/rl_table.py --out table.md \\
        "small, segregated=docs/results/rl/eval_small_seg" "small, not segregated=..." ...
    python benchmarks/rl_table.py --out docs/results/rl/table_marl.md --no-bold \\
        --group "MAPPO (small, 3 seeds)=benchmarl:*mappo_small_s*" \\
        "small, segregated=docs/results/rl/eval_small_seg_marl" ...
"""

from __future__ import annotations

import argparse
import fnmatch
import json
from pathlib import Path

import numpy as np


def group_cell(rows: dict, pattern: str) -> "tuple[float, float, int] | None":
    """Mean and sd over seeds (ddof 1; 0 for one seed) of the matching policies' mean f2, and
    the number of seeds; None if no policy matches."""
    f2 = [r["f2_mean"] for p, r in rows.items() if fnmatch.fnmatchcase(p, pattern)]
    if not f2:
        return None
    a = np.array(f2, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if len(a) > 1 else 0.0, len(a)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("columns", nargs="+", metavar="LABEL=FOLDER[+FOLDER...]",
                    help="a column: its label and the csc evaluate output folder(s)")
    ap.add_argument("--out", required=True, help="markdown file written")
    ap.add_argument("--rename", action="append", default=[], metavar="SPEC=LABEL",
                    help="show policy SPEC (e.g. a long benchmarl:PATH) as LABEL")
    ap.add_argument("--group", action="append", default=[], metavar="LABEL=PATTERN",
                    help="one row LABEL pooling the seeds whose policy spec matches PATTERN: "
                         "mean over seeds ± sd over seeds of the per-seed mean f2")
    ap.add_argument("--no-bold", action="store_true", help="do not bold the best per column")
    ap.add_argument("--caption", default="", help="a paragraph written above the table")
    ap.add_argument("--order", default="", metavar="SPEC,SPEC,...",
                    help="these policies' rows first, in this order (the others follow in the "
                         "order the folders list them)")
    args = ap.parse_args(argv)

    from csc_env.runs.files import write_text

    groups = []
    for spec in args.group:
        label, sep, pattern = spec.partition("=")
        if not sep or not pattern:
            raise SystemExit(f"--group {spec!r}: expected LABEL=PATTERN")
        groups.append((label, pattern))

    def grouped(p: str) -> bool:
        return any(fnmatch.fnmatchcase(p, pat) for _, pat in groups)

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
        policies += [p for p in rows if p not in policies and not grouped(p)]
    first = [p for p in args.order.split(",") if p]
    unknown = [p for p in first if p not in policies]
    if unknown:
        raise SystemExit(f"--order: no folder flew {', '.join(unknown)}")
    policies = first + [p for p in policies if p not in first]
    names = dict(r.split("=", 1) for r in args.rename)

    # every row's cells as (mean, sd, seeds or None)
    table = []
    for p in policies:
        table.append((f"`{names.get(p, p)}`",
                      [(r["f2_mean"], r["f2_sd"], None) if (r := rows.get(p)) else None
                       for _, rows, _ in cols]))
    for label, pattern in groups:
        table.append((label, [group_cell(rows, pattern) for _, rows, _ in cols]))
    best = [max((cells[j][0] for _, cells in table if cells[j] is not None), default=None)
            for j in range(len(cols))]
    lines = ["| policy | " + " | ".join(f"{label} ({n} worlds)" for label, _, n in cols) + " |",
             "|---|" + "---:|" * len(cols)]
    for name, cells in table:
        out = []
        for j, c in enumerate(cells):
            if c is None:
                out.append("–")  # not flown
                continue
            s = f"{100 * c[0]:.1f} ± {100 * c[1]:.1f}"
            out.append(f"**{s}**" if c[0] == best[j] and not args.no_bold else s)
        lines.append(f"| {name} | " + " | ".join(out) + " |")
    text = "\n".join(lines) + "\n"
    if args.caption:
        text = args.caption.strip() + "\n\n" + text
    write_text(args.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
