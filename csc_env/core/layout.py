"""Mission segregation: sub-areas, teams and their starts (docs/model.md §8).

A :class:`Layout` is everything the design vector ``x = (n_cX, n_cY, N_S1..N_S4, psi0, v)``
fixes: which team each agent is in, each team's sub-area (a cell rectangle), the initial
positions and headings, and the speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from csc_env.config import ConfigError, CSCConfig, DesignConfig
from csc_env.core.world import Grid

__all__ = ["Layout", "make_layout", "design_from_vector", "sub_area_rects"]

# Start edge and base heading (deg) of team i (docs/model.md §8): bottom, right, top, left.
_BASE_HEADING_DEG = (45.0, 135.0, 225.0, -45.0)


@dataclass(frozen=True)
class Layout:
    """Teams, sub-areas and initial states of one mission.

    Attributes:
        segregated: four teams in four sub-areas, or one team over the whole region.
        team_sizes: ``(T,)`` agents per team; agents are numbered team by team.
        team_of_agent: ``(N,)`` team index of each agent.
        rects: ``(T, 4)`` int ``[ix0, ix1, iy0, iy1]``: team ``t``'s domain is
            ``ix0 <= ix < ix1, iy0 <= iy < iy1``.
        start_pos: ``(N, 2)`` initial positions (m).
        start_heading: ``(N,)`` initial headings (rad).
        speed: flight speed ``v`` (m/s).
        design: the design vector this layout came from.
    """

    segregated: bool
    team_sizes: np.ndarray
    team_of_agent: np.ndarray
    rects: np.ndarray
    start_pos: np.ndarray
    start_heading: np.ndarray
    speed: float
    design: DesignConfig

    @property
    def n_agents(self) -> int:
        return int(self.team_sizes.sum())

    @property
    def n_teams(self) -> int:
        return int(len(self.team_sizes))

    @property
    def team_members(self) -> np.ndarray:
        """``(T, max_team)`` agent indices per team, ascending, padded with -1."""
        t_max = int(self.team_sizes.max())
        out = -np.ones((self.n_teams, t_max), dtype=np.int64)
        for t in range(self.n_teams):
            idx = np.flatnonzero(self.team_of_agent == t)
            out[t, : len(idx)] = idx
        return out

    def cell_team(self, grid: Grid) -> np.ndarray:
        """``(ny, nx)`` int: the team whose domain each cell is in."""
        out = np.zeros((grid.ny, grid.nx), dtype=np.int64)
        for t, (ix0, ix1, iy0, iy1) in enumerate(self.rects):
            out[iy0:iy1, ix0:ix1] = t
        return out

    def sub_area_km2(self, grid: Grid) -> np.ndarray:
        """``(T,)`` area of each team's domain (km^2)."""
        r = self.rects
        return (r[:, 1] - r[:, 0]) * (r[:, 3] - r[:, 2]) * grid.cell_area / 1e6


def sub_area_rects(grid: Grid, n_cx: int, n_cy: int) -> np.ndarray:
    """The four sub-areas split at the cross ``(n_cX, n_cY)`` (cells), as ``[ix0, ix1, iy0, iy1]``.

    S1 bottom-left, S2 bottom-right, S3 top-left, S4 top-right (docs/model.md §8).
    """
    if not (1 <= n_cx <= grid.nx - 1 and 1 <= n_cy <= grid.ny - 1):
        raise ConfigError(f"design: split (n_cx, n_cy) = ({n_cx}, {n_cy}) must lie inside the "
                          f"grid: n_cx in [1, {grid.nx - 1}], n_cy in [1, {grid.ny - 1}]")
    return np.array([
        [0, n_cx, 0, n_cy],
        [n_cx, grid.nx, 0, n_cy],
        [0, n_cx, n_cy, grid.ny],
        [n_cx, grid.nx, n_cy, grid.ny],
    ], dtype=np.int64)


def _edge_starts(grid: Grid, rects_m: np.ndarray, sizes: Sequence[int], psi0_deg: float):
    """Agents spread along the start edge of each group's rectangle, heading into it.

    ``rects_m[i] = (x0, x1, y0, y1)`` in metres; group 0 starts on the bottom edge, 1 on the
    right, 2 on the top, 3 on the left; agent ``j`` of ``n`` at fraction ``(j + 0.5) / n``.
    """
    pos, head = [], []
    for i, n in enumerate(sizes):
        x0, x1, y0, y1 = rects_m[i]
        f = (np.arange(n) + 0.5) / n
        if i == 0:
            p = np.stack([x0 + f * (x1 - x0), np.full(n, y0)], axis=1)
        elif i == 1:
            p = np.stack([np.full(n, x1), y0 + f * (y1 - y0)], axis=1)
        elif i == 2:
            p = np.stack([x0 + f * (x1 - x0), np.full(n, y1)], axis=1)
        else:
            p = np.stack([np.full(n, x0), y0 + f * (y1 - y0)], axis=1)
        pos.append(p)
        head.append(np.full(n, np.deg2rad(_BASE_HEADING_DEG[i] + psi0_deg)))
    return np.concatenate(pos).astype(np.float64), np.concatenate(head).astype(np.float64)


def make_layout(grid: Grid, design: DesignConfig, segregated: bool = True) -> Layout:
    """The teams, sub-areas and starts for a design vector.

    Segregated: team ``i`` owns sub-area ``S_i`` and starts on its edge (S1 bottom, S2 right,
    S3 top, S4 left), heading ``base_i + psi0``. Not segregated (the paper's comparison): one
    team of ``sum N_Si`` agents over the whole region, the same four start groups on the four
    edges of the whole region, same headings and speed.
    """
    sizes = np.asarray(design.team_sizes, dtype=np.int64)
    rects = sub_area_rects(grid, design.n_cx, design.n_cy)
    if segregated:
        rects_m = rects.astype(np.float64) * np.array([grid.dx, grid.dx, grid.dy, grid.dy])
        pos, head = _edge_starts(grid, rects_m, sizes, design.psi0_deg)
        team_of_agent = np.repeat(np.arange(4), sizes)
        team_sizes, team_rects = sizes, rects
    else:
        whole = np.array([[0.0, grid.width, 0.0, grid.height]] * 4)
        pos, head = _edge_starts(grid, whole, sizes, design.psi0_deg)
        team_of_agent = np.zeros(int(sizes.sum()), dtype=np.int64)
        team_sizes = np.array([int(sizes.sum())], dtype=np.int64)
        team_rects = np.array([[0, grid.nx, 0, grid.ny]], dtype=np.int64)
    return Layout(segregated=bool(segregated), team_sizes=team_sizes,
                  team_of_agent=team_of_agent.astype(np.int64), rects=team_rects,
                  start_pos=pos, start_heading=head, speed=float(design.speed_m_s), design=design)


def design_from_vector(x: Sequence[float]) -> DesignConfig:
    """A :class:`DesignConfig` from ``x = (n_cX, n_cY, N_S1, N_S2, N_S3, N_S4, psi0_deg, v)``.

    Integer entries must be whole numbers (a float like ``160.0`` is accepted).
    """
    x = list(x)
    if len(x) != 8:
        raise ConfigError(f"design vector must have 8 entries (n_cX, n_cY, N_S1..N_S4, psi0, v), got {len(x)}")
    names = ("n_cX", "n_cY", "N_S1", "N_S2", "N_S3", "N_S4")
    ints = []
    for name, val in zip(names, x[:6]):
        if not np.isfinite(val) or abs(val - round(val)) > 1e-9:
            raise ConfigError(f"design vector: {name} must be an integer, got {val!r}")
        ints.append(int(round(val)))
    for name, val in (("psi0", x[6]), ("v", x[7])):
        if not np.isfinite(val):
            raise ConfigError(f"design vector: {name} must be finite, got {val!r}")
    try:
        return DesignConfig(n_cx=ints[0], n_cy=ints[1], team_sizes=tuple(ints[2:6]),
                            psi0_deg=float(x[6]), speed_m_s=float(x[7]))
    except Exception as exc:  # pydantic ValidationError -> ConfigError naming the field
        raise ConfigError(f"design vector {x}: {exc}") from None
