"""The Pareto-front figure of a run, like the paper's Fig. 5 (matplotlib, Agg, imported lazily)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from csc_env.runs.files import atomic_write

__all__ = ["plot_pareto_front"]


def plot_pareto_front(records: list[dict], points: list[dict], reference: Optional[dict],
                      path: "str | Path", title: str = "") -> Path:
    """Plot every evaluated design (feasible / infeasible), the non-dominated ones and the reference.

    ``f1`` (agents) on x, ``f2`` (fraction of the initial uncertainty removed) on y. Front points
    carry error bars of the re-evaluation (mean +- sd over the re-evaluation seeds, drawn a little
    to the right of the search value); the reference design (the paper's Table 4 point) is a star,
    with its re-evaluation mean +- sd beside it. Written atomically as PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    fig, ax = plt.subplots(figsize=(7.5, 5.0), dpi=120)
    feas = [r for r in records if r["feasible"]]
    infeas = [r for r in records if not r["feasible"]]
    if infeas:
        ax.scatter([r["f1"] for r in infeas], [r["f2"] for r in infeas], s=12, marker="x",
                   color="tab:red", alpha=0.45, label=f"infeasible ({len(infeas)})")
    if feas:
        ax.scatter([r["f1"] for r in feas], [r["f2"] for r in feas], s=14, color="tab:blue",
                   alpha=0.45, label=f"feasible ({len(feas)})")
    if points:
        f1 = [p["f1"] for p in points]
        ax.plot(f1, [p["f2"] for p in points], "-o", color="black", ms=5, lw=1.2,
                label=f"non-dominated ({len(points)})")
        ax.errorbar([v + 0.25 for v in f1], [p["reeval_f2_mean"] for p in points],
                    yerr=[p["reeval_f2_sd"] for p in points], fmt="s", ms=3, color="tab:green",
                    capsize=2, lw=1, label="non-dominated, re-evaluated (mean ± sd)")
    if reference is not None:
        s, r = reference["search"], reference["reeval"]
        tag = "" if s.get("feasible", True) else ", infeasible"
        ax.scatter([s["f1"]], [s["f2"]], marker="*", s=220, color="gold", edgecolor="black",
                   zorder=5, label=f"{reference['label']} ({s['f2']:.3f}{tag})")
        ax.errorbar([s["f1"] + 0.25], [r["f2"]], yerr=[r["f2_sd"]], fmt="*", ms=7, color="darkorange",
                    capsize=2, zorder=5, label=f"{reference['label']} re-evaluated ({r['f2']:.3f} ± {r['f2_sd']:.3f})")
    ax.set_xlabel("f1: number of agents (min)")
    ax.set_ylabel("f2: fraction of initial uncertainty removed (max)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    path = Path(path)
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, format="png")
    plt.close(fig)
    return path
