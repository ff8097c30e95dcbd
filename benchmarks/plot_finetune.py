"""Held-out learning curves of fine-tuning runs (``csc train --config configs/ppo_ft_*.yaml``).

Each ``--run LABEL=FOLDER`` is a run folder whose ``evaluations.csv`` starts with the clone's own
evaluation (``timesteps`` 0); ``--line LABEL=F2`` draws a reference level (e.g. the teacher's f2
on the same worlds). Linear axes (the curves start at 0 agent-steps). Writes ``OUT.png`` and
``OUT.csv`` (every point).

Usage::

    python benchmarks/plot_finetune.py --out docs/results/rl/finetune/curves \\
        --run difference=runs/ft_paper --run team=runs/ft_paper_team --line greedy=0.556
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=FOLDER")
    ap.add_argument("--line", action="append", default=[], metavar="LABEL=F2",
                    help="a horizontal reference level (f2 as a fraction)")
    ap.add_argument("--title", default="held-out f2 (worlds 10000..10007)")
    ap.add_argument("--out", required=True, help="output path without suffix")
    args = ap.parse_args(argv)

    from csc_env.experiment import csv_text
    from csc_env.io import write_text
    from csc_env.plots import _plt, save_figure

    points = []
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), squeeze=False)
    for spec in args.run:
        label, sep, folder = spec.partition("=")
        if not sep:
            raise SystemExit(f"--run {spec!r}: expected LABEL=FOLDER")
        rows = list(csv.DictReader(open(Path(folder) / "evaluations.csv")))
        steps = [float(r["timesteps"]) for r in rows]
        wall = [float(r["wall_time_s"]) for r in rows]
        f2 = [float(r["f2_mean"]) for r in rows]
        points += [{"curve": label, "run": folder, "agent_steps": s, "wall_time_s": w, "f2": f}
                   for s, w, f in zip(steps, wall, f2)]
        for ax, x in zip(axes[0], (steps, wall)):
            ax.plot(x, [100 * v for v in f2], marker="o", ms=3, label=label)
    for spec in args.line:
        label, sep, value = spec.partition("=")
        if not sep:
            raise SystemExit(f"--line {spec!r}: expected LABEL=F2")
        for ax in axes[0]:
            ax.axhline(100 * float(value), ls="--", lw=1, color="gray")
            ax.annotate(label, (0, 100 * float(value)), xycoords=("axes fraction", "data"),
                        fontsize=8, color="gray", va="bottom")
    for ax, name in zip(axes[0], ("agent-steps", "wall time (s)")):
        ax.set_xlabel(name)
        ax.set_ylabel("held-out f2 (%)")
        ax.set_title(f"{args.title} vs {name}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out.with_suffix(".png"))
    write_text(out.with_suffix(".csv"), csv_text(points, float_format=".6g"))
    print(f"wrote {out.with_suffix('.png')}, {out.with_suffix('.csv')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
