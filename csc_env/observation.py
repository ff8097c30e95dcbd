"""Local probability-map observations of every UAV (SPEC section 10), batched.

Agent ``i``'s observation is built from agent ``i``'s own fused map only:

* ``window`` ``(4, K, K)``: a ``K x K`` window of its map centred on the UAV and rotated so the
  heading points up (row 0 is furthest ahead, column ``K-1`` is to the right), sampled at the
  nearest cell every ``dx`` metres; channels uncertainty ``phi``, probability ``P``,
  inside-own-sub-area mask (0 outside the region, where ``phi`` and ``P`` are 0 too), and
  teammates' positions (1 in the window cell nearest each teammate);
* ``coarse`` ``(G, G)``: mean uncertainty of its map over its team's sub-area in ``G x G``
  blocks (world frame, row 0 at the bottom);
* ``state`` ``(6,)``: ``x/W, y/H, cos psi, sin psi, v/v_max, remaining time / t_f``.

The flat observation is ``concat(window.ravel(), coarse.ravel(), state)``; its size depends on
``K`` and ``G`` only, never on the grid, so a policy trained on a small region runs on a large one.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .config import EnvConfig
from .core.simulation import Simulation

__all__ = ["ObservationBuilder", "N_WINDOW_CHANNELS", "N_STATE"]

N_WINDOW_CHANNELS = 4
N_STATE = 6


@njit(cache=True)
def _window_kernel(pos, heading, log_odds, log_odds0, map_of_agent, team_of_agent, members,
                   n_members, rects, dx, dy, nx, ny, k_phi, K, out):
    """Fill ``out (B, N, 4, K, K)`` with the rotated local windows."""
    nb, na = pos.shape[0], pos.shape[1]
    half = (K - 1) // 2
    out[:] = 0.0
    for b in range(nb):
        for i in range(na):
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            c = math.cos(heading[b, i])
            s = math.sin(heading[b, i])
            m = map_of_agent[i]
            t = team_of_agent[i]
            rx0, rx1, ry0, ry1 = rects[t, 0], rects[t, 1], rects[t, 2], rects[t, 3]
            for r in range(K):
                f = (half - r) * dx  # forward offset (m)
                for col in range(K):
                    sd = (col - half) * dx  # rightward offset (m)
                    px = x + f * c + sd * s
                    py = y + f * s - sd * c
                    if px < 0.0 or py < 0.0:
                        continue
                    ix = int(px / dx)
                    iy = int(py / dy)
                    if ix >= nx or iy >= ny:
                        continue
                    inside = rx0 <= ix < rx1 and ry0 <= iy < ry1
                    qv = log_odds[b, m, iy, ix] if inside else log_odds0[b, iy, ix]
                    out[b, i, 0, r, col] = math.exp(-k_phi * abs(qv))
                    out[b, i, 1, r, col] = 1.0 / (1.0 + math.exp(qv))
                    out[b, i, 2, r, col] = 1.0 if inside else 0.0
            for mm in range(n_members[t]):
                j = members[t, mm]
                if j == i:
                    continue
                ex = pos[b, j, 0] - x
                ey = pos[b, j, 1] - y
                f = (ex * c + ey * s) / dx
                sd = (ex * s - ey * c) / dx
                r = int(math.floor(half - f + 0.5))
                col = int(math.floor(sd + half + 0.5))
                if 0 <= r < K and 0 <= col < K:
                    out[b, i, 3, r, col] = 1.0


@njit(cache=True)
def _coarse_kernel(phi, map_idx, rect_idx, rects, G, out):
    """Block means ``out (B, J, G, G)`` of ``phi[b, map_idx[j]]`` over ``rects[rect_idx[j]]``."""
    nb = phi.shape[0]
    nj = map_idx.shape[0]
    cnt = np.zeros((G, G))
    for b in range(nb):
        for j in range(nj):
            m = map_idx[j]
            t = rect_idx[j]
            ix0, ix1, iy0, iy1 = rects[t, 0], rects[t, 1], rects[t, 2], rects[t, 3]
            w = ix1 - ix0
            h = iy1 - iy0
            acc = np.zeros((G, G))
            cnt[:] = 0.0
            for iy in range(iy0, iy1):
                gy = ((iy - iy0) * G) // h
                for ix in range(ix0, ix1):
                    gx = ((ix - ix0) * G) // w
                    acc[gy, gx] += phi[b, m, iy, ix]
                    cnt[gy, gx] += 1.0
            for gy in range(G):
                for gx in range(G):
                    out[b, j, gy, gx] = acc[gy, gx] / cnt[gy, gx] if cnt[gy, gx] > 0 else 0.0


class ObservationBuilder:
    """Builds the observations of all agents of all copies of a :class:`Simulation`.

    Args:
        sim: the simulation (any batch size).
        env_cfg: window size ``K`` and coarse size ``G``.
        speed_max: speed that normalises ``v`` (the upper design bound).
    """

    def __init__(self, sim: Simulation, env_cfg: EnvConfig, speed_max: float):
        self.sim = sim
        self.K = int(env_cfg.obs_window)
        self.G = int(env_cfg.obs_coarse)
        self.speed_max = float(speed_max)
        self.window_size = N_WINDOW_CHANNELS * self.K * self.K
        self.coarse_size = self.G * self.G
        self.size = self.window_size + self.coarse_size + N_STATE
        lay = sim.layout
        if sim.shared:
            self._map_idx = np.zeros(sim.n_teams, dtype=np.int64)
            self._rect_idx = np.arange(sim.n_teams, dtype=np.int64)
            self._coarse_of_agent = lay.team_of_agent
        else:
            self._map_idx = np.arange(sim.n_agents, dtype=np.int64)
            self._rect_idx = lay.team_of_agent.astype(np.int64)
            self._coarse_of_agent = np.arange(sim.n_agents, dtype=np.int64)

    def build(self, out: np.ndarray | None = None) -> np.ndarray:
        """``(B, N, size)`` float32 flat observations (written into ``out`` if given)."""
        sim, K, G = self.sim, self.K, self.G
        B, N = sim.batch, sim.n_agents
        if out is None:
            out = np.empty((B, N, self.size), dtype=np.float32)
        win = np.empty((B, N, N_WINDOW_CHANNELS, K, K), dtype=np.float32)
        g = sim.grid
        lay = sim.layout
        _window_kernel(sim.pos, sim.heading, sim.log_odds, sim.log_odds0, sim.map_of_agent,
                       lay.team_of_agent, sim.team_members, lay.team_sizes, lay.rects,
                       g.dx, g.dy, g.nx, g.ny, sim.k_phi, K, win)
        coarse = np.empty((B, len(self._map_idx), G, G), dtype=np.float32)
        _coarse_kernel(sim.phi, self._map_idx, self._rect_idx, lay.rects, G, coarse)
        out[..., : self.window_size] = win.reshape(B, N, -1)
        out[..., self.window_size: self.window_size + self.coarse_size] = \
            coarse[:, self._coarse_of_agent].reshape(B, N, -1)
        st = out[..., self.window_size + self.coarse_size:]
        st[..., 0] = sim.pos[..., 0] / g.width
        st[..., 1] = sim.pos[..., 1] / g.height
        st[..., 2] = np.cos(sim.heading)
        st[..., 3] = np.sin(sim.heading)
        st[..., 4] = sim.speed / self.speed_max
        st[..., 5] = (sim.n_steps - sim.k) / sim.n_steps
        return out

    def split(self, flat: np.ndarray) -> dict:
        """Views of a flat observation ``(..., size)`` as the ``Dict`` parts."""
        lead = flat.shape[:-1]
        w, c = self.window_size, self.coarse_size
        return {
            "window": flat[..., :w].reshape(*lead, N_WINDOW_CHANNELS, self.K, self.K),
            "coarse": flat[..., w:w + c].reshape(*lead, 1, self.G, self.G),
            "state": flat[..., w + c:],
        }
