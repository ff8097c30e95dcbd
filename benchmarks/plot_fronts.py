"""Pareto fronts of ``csc optimize`` runs with different inner controllers, in one figure, with
the hypervolume of each from one common reference point.

Each ``--run LABEL=FOLDER`` is a finished ``csc optimize`` run folder; its ``pareto.csv`` holds the
non-dominated feasible designs with ``f1`` (agents, minimised) and ``f2`` (uncertainty removed,
maximised) on the search worlds, and ``reeval_f2_mean`` on the re-evaluation worlds. The
hypervolume is pymoo's (``pymoo.indicators.hv.HV``) of the points ``(f1, -f2)`` (both minimised)
from the reference point ``(--ref-f1, -(--ref-f2))``, default ``(81, 0)``: one more agent than
the largest design of Table 2 (4 x 20) and no uncertainty removed, so every feasible design
counts. It is given for the search front and for the re-evaluated one (its non-dominated
subset). Writes ``OUT.png`` and ``OUT.json``.

Usage::

    python benchmarks/plot_fronts.py --out docs/results/rl/fronts \\
        --run learned=runs/nsga2-learned --run gradient=runs/nsga2-gradient
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np


def read_front(folder: Path) -> dict:
    rows = list(csv.DictReader((Path(folder) / "pareto.csv").open()))
    return {"f1": np.array([float(r["f1"]) for r in rows]),
            "f2": np.array([float(r["f2"]) for r in rows]),
            "reeval_f2": np.array([float(r["reeval_f2_mean"]) for r in rows])}


def non_dominated(f1: np.ndarray, f2: np.ndarray) -> np.ndarray:
    """Mask of the points no other point dominates (f1 smaller or equal, f2 larger or equal, one
    strictly)."""
    keep = np.ones(len(f1), dtype=bool)
    for i in range(len(f1)):
        dom = (f1 <= f1[i]) & (f2 >= f2[i]) & ((f1 < f1[i]) | (f2 > f2[i]))
        keep[i] = not dom.any()
    return keep


def hypervolume(f1: np.ndarray, f2: np.ndarray, ref: tuple[float, float]) -> float:
    from pymoo.indicators.hv import HV

    if len(f1) == 0:
        return 0.0
    return float(HV(ref_point=np.array([ref[0], -ref[1]]))(np.column_stack([f1, -f2])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=FOLDER")
    ap.add_argument("--out", required=True, help="output path without suffix")
    ap.add_argument("--ref-f1", type=float, default=81.0)
    ap.add_argument("--ref-f2", type=float, default=0.0)
    args = ap.parse_args(argv)

    from csc_env.runs.files import write_json
    from csc_env.experiment.plots import pyplot, save_figure

    ref = (args.ref_f1, args.ref_f2)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    record = {"reference_point": {"f1": ref[0], "f2": ref[1]},
              "hv_of": "(f1, -f2), both minimised, pymoo.indicators.hv.HV", "runs": {}}
    for spec in args.run:
        label, sep, folder = spec.partition("=")
        if not sep:
            raise SystemExit(f"--run {spec!r}: expected LABEL=FOLDER")
        fr = read_front(Path(folder))
        order = np.argsort(fr["f1"])
        re_mask = non_dominated(fr["f1"], fr["reeval_f2"])
        rec = {"folder": str(folder), "front_size": int(len(fr["f1"])),
               "hv_search": hypervolume(fr["f1"], fr["f2"], ref),
               "hv_reeval": hypervolume(fr["f1"][re_mask], fr["reeval_f2"][re_mask], ref),
               "front": [{"f1": float(a), "f2": float(b), "reeval_f2_mean": float(c)}
                         for a, b, c in zip(fr["f1"][order], fr["f2"][order],
                                            fr["reeval_f2"][order])]}
        record["runs"][label] = rec
        line, = ax.step(fr["f1"][order], 100 * fr["f2"][order], where="post", marker="o", ms=4,
                        label=f"{label}: search front (HV {rec['hv_search']:.2f})")
        ax.plot(fr["f1"][order], 100 * fr["reeval_f2"][order], "x", color=line.get_color(),
                label=f"{label}: re-evaluated (HV {rec['hv_reeval']:.2f})")
    ax.set_xlabel("f1: number of UAVs")
    ax.set_ylabel("f2: uncertainty removed (%)")
    ax.set_title(f"NSGA-II fronts, paper config (HV from f1 = {ref[0]:g}, f2 = {ref[1]:g})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out.with_suffix(".png"))
    write_json(out.with_suffix(".json"), record)
    for label, rec in record["runs"].items():
        print(f"{label:10s} front {rec['front_size']:3d} points, HV search {rec['hv_search']:.3f}, "
              f"re-evaluated {rec['hv_reeval']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
