"""Learning curves from training run folders: held-out f2 against agent-steps and wall time.

Each ``--run LABEL=FOLDER`` is one training seed of the curve ``LABEL`` (e.g. ``bc/small``); the
folder's ``evaluations.csv`` is read as ``csc train`` writes it:

* ``--algo bc`` (train/imitation.py): one row per DAgger round, ``agent_steps`` (agent-steps of
  data flown so far), ``wall_time_s`` (training time without the evaluations), ``eval_f2_mean``;
* ``--algo ppo`` (train/ppo.py): one row per evaluation, ``timesteps``, ``wall_time_s``,
  ``f2_mean``;
* ``--algo es`` (train/es/search.py): one row per evaluation of the centre, ``agent_steps``
  (of every member's missions flown so far), ``wall_time_s`` (without the evaluations),
  ``eval_f2_mean``;
* ``--algo mappo|ippo|...`` (BenchMARL, train/benchmarl_eval.py): one row per BenchMARL
  evaluation, ``agent_steps`` (frames x UAVs), ``wall_time_s`` (without the held-out
  evaluations), ``eval_f2_mean``; the csv is in BenchMARL's experiment folder, so FOLDER may be
  that folder or the ``runs/<name>`` folder holding it.

The seeds of one label are aligned row by row (the same evaluation schedule); the figure shows
their mean and the band mean ± sd (sd over seeds, ddof 1), one row of panels per config, against
agent-steps (left) and wall time (right). Writes ``OUT.png``, ``OUT.csv`` (every seed's points)
and ``OUT_mean.csv`` (mean, sd, seeds per point).

Usage::

    python benchmarks/plot_learning_curves.py --out docs/results/rl/curves \\
        --run bc/small=runs/bc_small_s1 --run bc/small=runs/bc_small_s2 ...
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np


def evaluations_csv(folder: Path) -> Path:
    """``FOLDER/evaluations.csv``, else the one in FOLDER's only BenchMARL experiment folder."""
    folder = Path(folder)
    if (folder / "evaluations.csv").is_file():
        return folder / "evaluations.csv"
    inner = sorted(folder.glob("*/evaluations.csv"))
    if len(inner) == 1:
        return inner[0]
    raise SystemExit(f"{folder}: no evaluations.csv" if not inner else
                     f"{folder}: several evaluations.csv below it; name one experiment folder")


def read_curve(folder: Path) -> dict:
    """``{"steps", "wall", "f2"}`` arrays of a run folder's evaluations.csv."""
    rows = list(csv.DictReader(evaluations_csv(folder).open()))
    if not rows:
        raise SystemExit(f"{folder}/evaluations.csv has no rows")
    steps_key = "agent_steps" if "agent_steps" in rows[0] else "timesteps"
    f2_key = "eval_f2_mean" if "eval_f2_mean" in rows[0] else "f2_mean"
    return {"steps": np.array([float(r[steps_key]) for r in rows]),
            "wall": np.array([float(r["wall_time_s"]) for r in rows]),
            "f2": np.array([float(r[f2_key]) for r in rows])}


def aggregate(curves: list) -> dict:
    """Mean and sd over seeds, point by point (truncated to the shortest seed)."""
    n = min(len(c["f2"]) for c in curves)
    out = {}
    for k in ("steps", "wall", "f2"):
        a = np.stack([c[k][:n] for c in curves])
        out[k] = a.mean(axis=0)
        out[k + "_sd"] = a.std(axis=0, ddof=1) if len(curves) > 1 else np.zeros(n)
    out["seeds"] = len(curves)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=FOLDER",
                    help="one seed's run folder of curve LABEL (ALGO/CONFIG, e.g. bc/small)")
    ap.add_argument("--out", required=True, help="output path without suffix")
    args = ap.parse_args(argv)

    from csc_env.experiment.runner import csv_text
    from csc_env.runs.files import write_text
    from matplotlib.ticker import NullFormatter

    from csc_env.experiment.plots import pyplot, save_figure

    groups = defaultdict(list)
    for spec in args.run:
        label, sep, folder = spec.partition("=")
        if not sep:
            raise SystemExit(f"--run {spec!r}: expected LABEL=FOLDER")
        groups[label].append((folder, read_curve(Path(folder))))
    points, means = [], []
    for label, runs in groups.items():
        for folder, c in runs:
            for i in range(len(c["f2"])):
                points.append({"curve": label, "run": folder, "point": i, "agent_steps": c["steps"][i],
                               "wall_time_s": c["wall"][i], "f2": c["f2"][i]})
        agg = aggregate([c for _, c in runs])
        for i in range(len(agg["f2"])):
            means.append({"curve": label, "point": i, "seeds": agg["seeds"],
                          "agent_steps": agg["steps"][i], "wall_time_s": agg["wall"][i],
                          "wall_time_sd": agg["wall_sd"][i], "f2_mean": agg["f2"][i],
                          "f2_sd": agg["f2_sd"][i]})
        groups[label] = agg
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out.with_suffix(".csv"), csv_text(points, float_format=".6g"))
    write_text(out.with_name(out.name + "_mean.csv"), csv_text(means, float_format=".6g"))

    configs = sorted({label.split("/")[-1] for label in groups})
    plt = pyplot()
    fig, axes = plt.subplots(len(configs), 2, figsize=(10, 3.6 * len(configs)), squeeze=False)
    for row, conf in enumerate(configs):
        for label, agg in groups.items():
            if label.split("/")[-1] != conf:
                continue
            algo = label.split("/")[0]
            for col, (x, name) in enumerate((("steps", "agent-steps"), ("wall", "wall time (s)"))):
                ax = axes[row, col]
                lo, hi = agg["f2"] - agg["f2_sd"], agg["f2"] + agg["f2_sd"]
                line, = ax.plot(agg[x], 100 * agg["f2"], marker="o", ms=3,
                                label=f"{algo} ({agg['seeds']} seeds)")
                ax.fill_between(agg[x], 100 * lo, 100 * hi, color=line.get_color(), alpha=0.2)
                ax.set_xscale("log")  # BC's few rounds and PPO's many evaluations on one axis
                ax.xaxis.set_minor_formatter(NullFormatter())
                ax.set_xlabel(name + " (log scale)")
                ax.set_ylabel("held-out f2 (%)")
                ax.set_title(f"{conf}: f2 vs {name}")
                ax.grid(alpha=0.3)
                ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out.with_suffix(".png"))
    print(f"wrote {out.with_suffix('.png')}, {out.with_suffix('.csv')}, "
          f"{out.with_name(out.name + '_mean.csv')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
