"""Rendering of a :class:`~csc_env.core.Simulation` (copy 0) for the env's ``render()``.

One frame shows the region with the team uncertainty map ``phi`` (eq. 6, 0 = certain), the
sub-area borders (S1..S4), every UAV (coloured by team) with its heading, its sensor footprint
(radius ``R_s``, eq. 1) and its trail, and the hidden targets: found (sighted with ``Z = 1`` by
its team) and not yet found. The title gives the time and the fraction of the region's initial
uncertainty removed so far (``f2`` at ``t_f``).

matplotlib is imported here only, and only when a frame is first drawn; frames are drawn with
the Agg canvas (no pyplot, no global backend change). ``human`` mode shows the same frame in a
pyplot window when a display exists, and otherwise warns once and draws nothing.
"""

from __future__ import annotations

import os
import sys
import warnings

import numpy as np

__all__ = ["Renderer", "has_display"]

_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}
_TEAM_COLOURS = ("#ff7f0e", "#e377c2", "#17becf", "#ffffff", "#bcbd22", "#9467bd")


def has_display() -> bool:
    """Whether a window can be opened (Linux needs ``DISPLAY`` or ``WAYLAND_DISPLAY``)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


class Renderer:
    """Draws frames of copy 0 of a simulation; artists are built once and updated per frame.

    Args:
        sim: the simulation to draw.
        fps: frames per second of ``human`` mode.
        size_px: width and height of the image (pixels).
    """

    def __init__(self, sim, fps: float = 10.0, size_px: int = 640):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import EllipseCollection, LineCollection
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        self.sim = sim
        self.fps = float(fps)
        g = sim.grid
        W, H = g.width, g.height
        dpi = 100
        self.fig = Figure(figsize=(size_px / dpi, size_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.ax = self.fig.add_axes([0.1, 0.14, 0.72, 0.78])
        cax = self.fig.add_axes([0.85, 0.14, 0.03, 0.78])
        self.image = ax.imshow(np.ones((g.ny, g.nx)), origin="lower", extent=(0, W, 0, H),
                               cmap="viridis", vmin=0.0, vmax=1.0, interpolation="nearest")
        cb = self.fig.colorbar(self.image, cax=cax)
        cb.set_label("team uncertainty $\\phi$")
        ax.set_xlim(0, W)
        ax.set_ylim(0, H)
        ax.set_xlabel("x (km)")
        ax.set_ylabel("y (km)")
        ticks = np.linspace(0, W, 6)
        ax.set_xticks(ticks, [f"{t / 1000:g}" for t in ticks])
        ticks = np.linspace(0, H, 6)
        ax.set_yticks(ticks, [f"{t / 1000:g}" for t in ticks])
        lay = sim.layout
        for t, (ix0, ix1, iy0, iy1) in enumerate(lay.rects):
            ax.add_patch(Rectangle((ix0 * g.dx, iy0 * g.dy), (ix1 - ix0) * g.dx, (iy1 - iy0) * g.dy,
                                   fill=False, edgecolor="white", linewidth=1.5, zorder=2))
            if lay.n_teams > 1:
                ax.text(ix0 * g.dx + 0.02 * W, iy1 * g.dy - 0.02 * H, f"S{t + 1}", color="white",
                        ha="left", va="top", fontsize=11, fontweight="bold", zorder=6)
        colours = np.array([_TEAM_COLOURS[t % len(_TEAM_COLOURS)] for t in lay.team_of_agent])
        self.trails = LineCollection([], colors=colours, linewidths=1.0, alpha=0.8, zorder=3)
        ax.add_collection(self.trails)
        R = 2.0 * sim.footprint_radius
        n = sim.n_agents
        self.footprints = EllipseCollection(np.full(n, R), np.full(n, R), np.zeros(n), units="xy",
                                            offsets=np.zeros((n, 2)), offset_transform=ax.transData,
                                            facecolors="none", edgecolors=colours, linewidths=1.0,
                                            zorder=4)
        ax.add_collection(self.footprints)
        self.uavs = ax.quiver(np.zeros(n), np.zeros(n), np.ones(n), np.zeros(n), color=colours,
                              angles="xy", scale_units="xy", scale=1.0 / (0.04 * max(W, H)),
                              width=0.006, zorder=5, pivot="middle")
        self.found = ax.scatter([], [], s=40, marker="o", facecolors="lime", edgecolors="black",
                                linewidths=0.8, zorder=6, label="target found")
        self.hidden = ax.scatter([], [], s=30, marker="x", c="red", linewidths=1.2, zorder=6,
                                 label="target not found")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8,
                  frameon=False)
        self.title = ax.set_title("", fontsize=10)
        self._window = None
        self._warned = False

    def _update(self, trail: np.ndarray) -> None:
        sim = self.sim
        g = sim.grid
        self.image.set_data(sim.team_uncertainty()[0])
        pos = sim.pos[0]
        self.trails.set_segments(list(np.swapaxes(trail, 0, 1)))
        self.footprints.set_offsets(pos)
        self.uavs.set_offsets(pos)
        self.uavs.set_UVC(np.cos(sim.heading[0]), np.sin(sim.heading[0]))
        n_t = int(sim.n_targets[0])
        cells = sim.targets[0, :n_t]
        xy = np.stack([(cells[:, 1] + 0.5) * g.dx, (cells[:, 0] + 0.5) * g.dy], axis=1).reshape(-1, 2)
        seen = sim.first_sight[0, :n_t] >= 0
        self.found.set_offsets(xy[seen])
        self.hidden.set_offsets(xy[~seen])
        removed = float((sim.team_phi_sum0[0] - sim.team_phi_sum[0]).sum() / sim.region_phi_sum0[0])
        self.title.set_text(f"t = {sim.k * sim.dt:g} / {sim.n_steps * sim.dt:g} s   "
                            f"uncertainty removed {100 * removed:.1f} %\n"
                            f"targets found {int(seen.sum())}/{n_t}")

    def rgb_array(self, trail: np.ndarray) -> np.ndarray:
        """The frame as an ``(H, W, 3)`` uint8 image.

        Args:
            trail: ``(T, N, 2)`` positions so far (m), oldest first.
        """
        self._update(trail)
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def show(self, trail: np.ndarray) -> None:
        """Show the frame in a window (``human`` mode); without a display warn once, do nothing."""
        if self._warned:  # no window can be shown here; said so once
            return
        if not has_display():
            self._headless("no display found")
            return
        import matplotlib
        import matplotlib.pyplot as plt

        backend = str(matplotlib.get_backend()).lower()
        if backend in _NON_INTERACTIVE or backend.startswith("module://matplotlib_inline"):
            self._headless(f"matplotlib backend {backend!r} cannot open a window")
            return
        frame = self.rgb_array(trail)
        try:
            if self._window is None or not plt.fignum_exists(self._window[0].number):
                fig = plt.figure("csc_v0", figsize=(frame.shape[1] / 100, frame.shape[0] / 100))
                ax = fig.add_axes([0, 0, 1, 1])
                ax.set_axis_off()
                self._window = (fig, ax.imshow(frame))
            else:
                self._window[1].set_data(frame)
            plt.pause(1.0 / self.fps)
        except Exception as exc:  # e.g. a DISPLAY that points nowhere (TclError)
            self._window = None
            self._headless(f"opening a window failed ({type(exc).__name__}: {exc})")

    def _headless(self, why: str) -> None:
        warnings.warn(f"csc_v0 render_mode='human': {why}; nothing is shown "
                      "(use render_mode='rgb_array' to get frames)", stacklevel=4)
        self._warned = True

    def close(self) -> None:
        """Release the figure and close the window."""
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
        self.fig.clear()
