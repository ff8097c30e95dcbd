"""Figures of missions and comparisons (matplotlib, Agg backend, imported lazily).

:func:`write_mission_figures` draws the analogues of the paper's Figs. 6 and 7 for a
:class:`~csc_env.experiment.missions.MissionResult`: the agents' paths over the final uncertainty map with
the sub-area borders and the targets (found or not), and the mean uncertainty of every sub-area
over time (with the numbers beside it as CSV); optionally an animated GIF. Every file is
written atomically (a crash leaves no half-written figure).
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from csc_env.runs.files import atomic_write

__all__ = ["write_mission_figures", "plot_paths", "plot_uncertainty_history", "save_figure",
           "write_gif", "group_of_agent", "TEAM_COLOURS", "plot_summary", "plot_compare"]

#: One colour per start group / team (S1..S4).
TEAM_COLOURS = ("#1f9bff", "#ff7f0e", "#e633ff", "#ff2020")


def pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover - backend already fixed by the user
            pass
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: "str | Path", dpi: int = 130) -> Path:
    """Save a matplotlib figure atomically (PNG) and close it."""
    path = Path(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
    with atomic_write(path, "wb") as fh:
        fh.write(buf.getvalue())
    return path


def group_of_agent(result) -> np.ndarray:
    """``(N,)`` start group (0..3) of each agent: its team when segregated, else its start edge."""
    sizes = np.asarray(result.sim.layout.design.team_sizes)
    return np.repeat(np.arange(len(sizes)), sizes)


def _area_labels(sim) -> list:
    lay, g = sim.layout, sim.grid
    km2 = lay.sub_area_km2(g)
    if lay.segregated:
        return [f"S{t + 1}\n{a:.1f} km²" for t, a in enumerate(km2)]
    return [f"O, one team\n{km2[0]:.0f} km²"]


def _draw_map(ax, sim, b: int, field: np.ndarray, fig, cbar: bool = True):
    g = sim.grid
    ext = (0, g.width / 1e3, 0, g.height / 1e3)
    # grey map (black = certain, white = phi 1) so coloured paths and markers stand out
    im = ax.imshow(field, origin="lower", extent=ext, cmap="gray", vmin=0.0, vmax=1.0,
                   interpolation="nearest")
    if cbar:
        cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
        cb.set_label("uncertainty φ = exp(−k_φ |Q|)")
    for t, (ix0, ix1, iy0, iy1) in enumerate(sim.layout.rects):
        x0, x1, y0, y1 = ix0 * g.dx / 1e3, ix1 * g.dx / 1e3, iy0 * g.dy / 1e3, iy1 * g.dy / 1e3
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="#ffd400", lw=1.8, ls="--")
        ax.text((x0 + x1) / 2, (y0 + y1) / 2, _area_labels(sim)[t], color="white", fontsize=10,
                ha="center", va="center", fontweight="bold",
                bbox=dict(boxstyle="round,pad=0.2", fc="black", alpha=0.45, lw=0))
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.set_aspect("equal")
    return im


def _draw_targets(ax, sim, b: int, upto_step: Optional[int] = None):
    g = sim.grid
    n_t = int(sim.n_targets[b])
    if n_t == 0:
        return
    tg = sim.targets[b, :n_t]  # [iy, ix]
    xs = (tg[:, 1] + 0.5) * g.dx / 1e3
    ys = (tg[:, 0] + 0.5) * g.dy / 1e3
    fs = sim.first_sight[b, :n_t]
    found = fs >= 0 if upto_step is None else (fs >= 0) & (fs <= upto_step)
    ax.scatter(xs[found], ys[found], marker="o", s=30, facecolor="#39ff14", edgecolor="black",
               lw=0.8, zorder=5, label=f"target found ({int(found.sum())})")
    ax.scatter(xs[~found], ys[~found], marker="x", s=28, color="#ff2d55", lw=1.4, zorder=5,
               label=f"target missed ({int((~found).sum())})")


def plot_paths(result, b: int = 0, title: str = ""):
    """Fig. 6 analogue: paths of copy ``b`` over its final uncertainty map. Returns the figure."""
    plt = pyplot()
    sim = result.sim
    fig, ax = plt.subplots(figsize=(8.2, 7.0))
    _draw_map(ax, sim, b, sim.team_uncertainty()[b], fig)
    grp = group_of_agent(result)
    if result.paths is not None:
        p = result.paths[b] / 1e3  # (K+1, N, 2)
        for i in range(p.shape[1]):
            c = TEAM_COLOURS[grp[i] % len(TEAM_COLOURS)]
            ax.plot(p[:, i, 0], p[:, i, 1], color=c, lw=1.0, alpha=0.95)
        for gi in np.unique(grp):
            sel = grp == gi
            c = TEAM_COLOURS[gi % len(TEAM_COLOURS)]
            ax.scatter(p[0, sel, 0], p[0, sel, 1], s=16, marker="s", color=c, edgecolor="black",
                       lw=0.5, zorder=6,
                       label=(f"team {gi + 1} ({sel.sum()} UAVs)" if sim.layout.segregated
                              else f"start group {gi + 1} ({sel.sum()} UAVs)"))
        ax.scatter(p[-1, :, 0], p[-1, :, 1], s=22, marker="^", color="#ffd400", edgecolor="black",
                   lw=0.5, zorder=6, label="position at t_f")
    _draw_targets(ax, sim, b)
    m = result.metrics[b]
    ax.set_title((title + "\n" if title else "")
                 + f"world {result.world_seeds[b]}: f2 = {100 * m.f2:.1f} % of the uncertainty "
                   f"removed, {m.detected_sighting}/{m.n_targets} targets seen", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=3, fontsize=8,
              framealpha=0.9)
    return fig


def plot_uncertainty_history(result, b: int = 0, title: str = ""):
    """Fig. 7 analogue: mean uncertainty ``phibar_Si(t)`` of every sub-area (copy ``b``)."""
    plt = pyplot()
    sim = result.sim
    hist = result.metrics[b].mean_uncertainty  # (K+1, T)
    if hist is None:
        raise ValueError("the mission was run without recording (Simulation(record=False))")
    t = np.arange(hist.shape[0]) * sim.dt
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    labels = _area_labels(sim)
    for j in range(hist.shape[1]):
        c = TEAM_COLOURS[j % len(TEAM_COLOURS)] if sim.layout.segregated else "black"
        ax.plot(t, hist[:, j], color=c, lw=2, label=labels[j].replace("\n", " (") + ")")
    cells = sim.team_cells.astype(float)
    region = (hist * cells).sum(1) / cells.sum()
    if sim.layout.segregated:
        ax.plot(t, region, color="black", lw=1.5, ls="--", label="whole region O")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("mean uncertainty φ̄ of the sub-area")
    ax.set_xlim(0, t[-1])
    ax.set_ylim(0, max(1e-3, float(hist.max()) * 1.05))
    ax.grid(alpha=0.3)
    m = result.metrics[b]
    ax.set_title((title + "\n" if title else "")
                 + f"world {result.world_seeds[b]}: φ̄(t_f)/φ̄(0) = "
                 + ", ".join(f"{r:.2f}" for r in np.atleast_1d(m.ratio))
                 + f"; f2 = {100 * m.f2:.1f} %", fontsize=10)
    ax.legend(fontsize=9)
    return fig


def _write_history_csv(result, b: int, path: Path) -> Path:
    hist = result.metrics[b].mean_uncertainty
    sim = result.sim
    names = ([f"S{j + 1}" for j in range(hist.shape[1])] if sim.layout.segregated else ["O"])
    with atomic_write(path, newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s"] + [f"mean_uncertainty_{n}" for n in names])
        for k in range(hist.shape[0]):
            w.writerow([f"{k * sim.dt:g}"] + [f"{v:.6f}" for v in hist[k]])
    return path


def write_gif(result, path: "str | Path", b: int = 0, title: str = "", fps: int = 8,
              max_frames: int = 60) -> Path:
    """Animated GIF of copy ``b``: trails growing over the uncertainty map.

    If the mission recorded map snapshots (``result.extra["frames"]``: a list of
    ``(step, (ny, nx) map)`` of copy 0), each frame shows the map of its step; otherwise the
    final map is the background (said in the title).
    """
    plt = pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    sim = result.sim
    if result.paths is None:
        raise ValueError("write_gif needs recorded paths (run_missions(record_paths=True))")
    frames = result.extra.get("frames") if b == 0 else None
    K = result.paths.shape[1] - 1
    if frames:
        steps = [k for k, _ in frames]
        maps = [m for _, m in frames]
    else:
        steps = sorted(set(np.linspace(0, K, min(max_frames, K + 1)).round().astype(int)))
        maps = None
    if len(steps) > max_frames:
        pick = np.linspace(0, len(steps) - 1, max_frames).round().astype(int)
        steps = [steps[i] for i in pick]
        maps = [maps[i] for i in pick] if maps is not None else None
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    im = _draw_map(ax, sim, b, maps[0] if maps else sim.team_uncertainty()[b], fig)
    grp = group_of_agent(result)
    p = result.paths[b] / 1e3
    lines = [ax.plot([], [], color=TEAM_COLOURS[grp[i] % 4], lw=1.5)[0] for i in range(p.shape[1])]
    heads = ax.scatter(p[0, :, 0], p[0, :, 1], s=18, c=[TEAM_COLOURS[x % 4] for x in grp],
                       edgecolor="black", lw=0.6, zorder=6)
    n_t = int(sim.n_targets[b])
    tg = sim.targets[b, :n_t]
    txy = np.stack([(tg[:, 1] + 0.5) * sim.grid.dx / 1e3, (tg[:, 0] + 0.5) * sim.grid.dy / 1e3], 1)
    fs = sim.first_sight[b, :n_t]
    found_sc = ax.scatter([], [], marker="o", s=22, facecolor="#39ff14", edgecolor="black", lw=0.7,
                          zorder=5, label="target found")
    missed_sc = ax.scatter([], [], marker="x", s=22, color="#ff2d55", lw=1.2, zorder=5,
                           label="target not yet found")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=7)
    fig.subplots_adjust(bottom=0.17)  # room for the legend below the axes (saved without "tight")
    bg = "" if maps else " (final map)"
    ttl = ax.set_title("", fontsize=9)

    def update(j):
        k = steps[j]
        if maps:
            im.set_data(maps[j])
        for i, ln in enumerate(lines):
            ln.set_data(p[: k + 1, i, 0], p[: k + 1, i, 1])
        heads.set_offsets(p[k])
        seen = (fs >= 0) & (fs <= k)
        found_sc.set_offsets(txy[seen] if seen.any() else np.empty((0, 2)))
        missed_sc.set_offsets(txy[~seen] if (~seen).any() else np.empty((0, 2)))
        ttl.set_text((title + "\n" if title else "") + f"t = {k * sim.dt:.0f} s{bg}, "
                     f"{int(seen.sum())}/{n_t} targets seen")
        return [im, heads, ttl, found_sc, missed_sc, *lines]

    anim = FuncAnimation(fig, update, frames=len(steps), blit=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".gif", dir=path.parent)
    os.close(fd)
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps), dpi=80)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; like every other result file (csc_env/io.py)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return path


def write_mission_figures(result, out_dir: "str | Path", prefix: str = "", title: str = "",
                          gif: bool = False) -> list:
    """The paper's Figs. 6 and 7 for copy 0 of a mission result, plus the numbers beside them.

    Writes ``{prefix}paths.png`` (agent paths over the final uncertainty map, sub-area borders
    labelled S1..S4 with their areas, targets found / missed), ``{prefix}uncertainty.png`` and
    ``{prefix}uncertainty.csv`` (mean uncertainty of each sub-area per step) and, with ``gif``,
    ``{prefix}mission.gif``.

    Args:
        result: a :class:`~csc_env.experiment.missions.MissionResult` (paths recorded for the path figure).
        out_dir: directory (created if missing).
        prefix: file-name prefix, e.g. ``"seg_"``.
        title: first line of every figure's title.
        gif: also write the animation.

    Returns:
        The paths written.
    """
    if gif and result.paths is None:
        raise ValueError("gif=True needs recorded paths (run_missions(record_paths=True))")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [save_figure(plot_paths(result, 0, title), out / f"{prefix}paths.png")]
    if result.metrics[0].mean_uncertainty is not None:
        written.append(save_figure(plot_uncertainty_history(result, 0, title),
                                   out / f"{prefix}uncertainty.png"))
        written.append(_write_history_csv(result, 0, out / f"{prefix}uncertainty.csv"))
    if gif:
        written.append(write_gif(result, out / f"{prefix}mission.gif", 0, title))
    return written


def _short(spec: str) -> str:
    """``ppo:runs/x/best.zip`` -> ``ppo:x/best`` for axis labels."""
    name, _, arg = str(spec).partition(":")
    if not arg:
        return str(spec)
    p = Path(arg)
    return f"{name}:{p.parent.name + '/' if p.parent.name else ''}{p.stem}"


def plot_summary(summary: Sequence[dict], rows: Sequence[dict], path: "str | Path", *,
                 by: Optional[str] = "fusion", paper: Optional[dict] = None,
                 title: str = "") -> Path:
    """The one bar-chart style of the experiment tables (``compare.png``, ``evaluate.png``).

    Each bar is one setting: its mean, sd error bar, min / max markers (open diamonds) and the
    per-world values (dots); the mean is written inside the bar at its foot, so no marker can
    cover it. Segregated bars are blue, not segregated orange.

    Args:
        summary: rows of :func:`csc_env.experiment.runner.summarise`.
        rows: the per-world rows they summarise (for the dots).
        by: ``"fusion"``: one panel of f2 (%) per fusion mode (``csc compare``); ``None``: one
            panel per metric, f2 and targets sighted (``csc evaluate``).
        paper: ``{True: f2, False: f2}`` drawn as stars on the gradient / consensus bars.
    """
    plt = pyplot()
    policies = list(dict.fromkeys(s["policy"] for s in summary))
    segs = list(dict.fromkeys(bool(s["segregated"]) for s in summary))
    if by == "fusion":
        panels = [(fu, "f2", 100.0, f"fusion: {fu}") for fu in dict.fromkeys(s["fusion"] for s in summary)]
        ylabel = {"f2": "f2: uncertainty removed (%)"}
    else:
        panels = [(None, "f2", 1.0, "f2"), (None, "detected_sighting", 1.0, "targets sighted")]
        ylabel = {"f2": "f2 (fraction of uncertainty removed)",
                  "detected_sighting": "targets detected (sighting)"}
    width = 0.8 / max(1, len(segs))
    fig, axes = plt.subplots(1, len(panels), figsize=(max(4.2, 1.4 + 1.1 * len(policies) * len(segs))
                                                      * len(panels), 4.6), squeeze=False)
    for a, (fu, key, scale, ptitle) in enumerate(panels):
        ax = axes[0, a]
        lo_all = [0.0]
        for s_i, seg in enumerate(segs):
            for p_i, pol in enumerate(policies):
                sel = [s for s in summary if s["policy"] == pol and bool(s["segregated"]) == seg
                       and (fu is None or s["fusion"] == fu)]
                if not sel:
                    continue
                s = sel[0]
                x = p_i + (s_i - (len(segs) - 1) / 2) * width
                mean, sd = scale * s[f"{key}_mean"], scale * s[f"{key}_sd"]
                lo, hi = scale * s[f"{key}_min"], scale * s[f"{key}_max"]
                colour = "#1f77b4" if seg else "#ff7f0e"
                ax.bar([x], [mean], width * 0.92, yerr=[sd], capsize=4, alpha=0.8, color=colour,
                       error_kw=dict(lw=1.3),
                       label=("segregated (4 teams)" if seg else "not segregated (1 team)")
                       if p_i == 0 else None)
                pts = [scale * r[key] for r in rows if r["policy"] == pol
                       and bool(r["segregated"]) == seg and (fu is None or r["fusion"] == fu)]
                ax.plot(x + np.linspace(-0.3, 0.3, len(pts)) * width, pts, ".", color="k", ms=3,
                        alpha=0.6, zorder=4, label="per world" if (a, s_i, p_i) == (0, 0, 0) else None)
                ax.scatter([x, x], [lo, hi], marker="D", s=16, facecolor="none", edgecolor="black",
                           lw=0.8, zorder=5, label="min / max" if (a, s_i, p_i) == (0, 0, 0) else None)
                ax.annotate(f"{mean:.3g}" if scale == 1.0 else f"{mean:.1f}", (x, 0),
                            xytext=(0, 4), textcoords="offset points", ha="center", va="bottom",
                            fontsize=8, color="white", fontweight="bold", zorder=7,
                            bbox=dict(boxstyle="round,pad=0.15", fc="black", alpha=0.55, lw=0))
                lo_all.append(lo)
                if paper and fu == "consensus" and pol == "gradient" and seg in paper:
                    ax.scatter([x], [scale * paper[seg]], marker="*", s=160, color="black", zorder=6,
                               label="paper" if seg == segs[0] else None)
        ax.set_xticks(range(len(policies)))
        ax.set_xticklabels([_short(p) for p in policies], rotation=15 if len(policies) > 3 else 0,
                           ha="right" if len(policies) > 3 else "center", fontsize=8)
        ax.set_title(ptitle)
        ax.grid(axis="y", alpha=0.3)
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_ylim(bottom=min(lo_all) - (5.0 if scale != 1.0 else 0.05 * max(1e-9, ax.get_ylim()[1]))
                    if min(lo_all) < 0 else 0.0)
        ax.margins(y=0.12)
        if a == 0 or by is None:
            ax.set_ylabel(ylabel.get(key, key))
    axes[0, 0].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)


def plot_compare(rows: Sequence[dict], path: "str | Path", paper: Optional[dict] = None,
                 title: str = "") -> Path:
    """``compare.png`` from summary rows alone (no per-world dots); see :func:`plot_summary`."""
    return plot_summary(rows, [], path, by="fusion", paper=paper, title=title)
