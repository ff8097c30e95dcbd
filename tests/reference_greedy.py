"""Plain (numpy + per-cell Python) twin of the greedy planner in ``baselines/_greedy_kernels.py``.

Written from the model in ``baselines/greedy.py``'s docstring, not from the kernel: footprints
are boolean masks over the whole grid, paths come from the numpy kinematics
``csc_env.core.models.unicycle_step``, expectations from ``math.comb``.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from csc_env.policy import Policy
from csc_baselines.gradient import exact_turn_rate
from csc_baselines._greedy_kernels import TIE_RTOL
from csc_baselines.greedy import candidate_plans, look_scale
from csc_env.core.models import unicycle_step


def expected_uncertainty(log_odds: float, n: int, scale: float, p: float, q: float,
                         k_phi: float) -> float:
    """``E[phi]`` of a cell of log-odds ``Q`` after ``n`` looks, each adding
    ``scale ln(q/p)`` (positive) or ``scale ln((1-q)/(1-p))`` (negative)."""
    prob = 1.0 / (1.0 + math.exp(log_odds))
    hit, miss = math.log(q / p), math.log((1 - q) / (1 - p))
    total = 0.0
    for k in range(n + 1):
        w = math.comb(n, k) * (prob * p ** k * (1 - p) ** (n - k)
                               + (1 - prob) * q ** k * (1 - q) ** (n - k))
        total += w * math.exp(-k_phi * abs(log_odds + scale * (k * hit + (n - k) * miss)))
    return total


def expected_uncertainty_cells(log_odds: np.ndarray, n: np.ndarray, scale: float, p: float,
                               q: float, k_phi: float, prob=None) -> np.ndarray:
    """:func:`expected_uncertainty` of many cells at once (``log_odds``, ``n``: ``(m,)``); the
    looks' outcomes weighed by ``prob`` (``(m,)``, a cell's chance of a target; default the
    map's own ``P``)."""
    from scipy.special import comb

    n = np.asarray(n, dtype=np.int64)[:, None]
    k = np.arange(int(n.max(initial=0)) + 1)[None, :]
    ok = k <= n
    nk = np.where(ok, n - k, 0)
    prob = (1.0 / (1.0 + np.exp(log_odds)) if prob is None else np.asarray(prob, float))[:, None]
    w = comb(n, k) * (prob * p ** k * (1 - p) ** nk + (1 - prob) * q ** k * (1 - q) ** nk)
    hit, miss = math.log(q / p), math.log((1 - q) / (1 - p))
    phi = np.exp(-k_phi * np.abs(log_odds[:, None] + scale * (k * hit + nk * miss)))
    return np.where(ok, w * phi, 0.0).sum(axis=1)


def path_of(sim, x: float, y: float, psi: float, plan) -> list:
    """Positions after each step of the turn rates ``plan``."""
    pos, heading = np.array([x, y]), np.array(psi)
    out = []
    for u in plan:
        pos, heading, _ = unicycle_step(pos, heading, sim.speed, np.array(u), sim.dt,
                                        sim.cfg.uav.turn_rate_max_rad_s, sim.grid.width,
                                        sim.grid.height, sim.cfg.uav.boundary)
        out.append((float(pos[0]), float(pos[1])))
    return out


def look_counts(sim, path: list, team: int) -> np.ndarray:
    """``(ny, nx)`` looks of a path on the team's domain (cell centres within ``R_s``)."""
    g = sim.grid
    xc = (np.arange(g.nx) + 0.5) * g.dx
    yc = (np.arange(g.ny) + 0.5) * g.dy
    ix0, ix1, iy0, iy1 = sim.layout.rects[team]
    domain = np.zeros((g.ny, g.nx), dtype=bool)
    domain[iy0:iy1, ix0:ix1] = True
    counts = np.zeros((g.ny, g.nx), dtype=np.int64)
    for x, y in path:
        d2 = (xc[None, :] - x) ** 2 + (yc[:, None] - y) ** 2
        counts += (d2 <= sim.footprint_radius ** 2) & domain
    return counts


def greedy_reference(sim, horizon: int, n_turns: int, paths: str = "constant"):
    """``(turn_rates (B, N), gains (B, N, U))`` of every agent, planned team by team, agents in
    index order, each counting its lower-index teammates' chosen paths."""
    h = max(1, min(horizon, sim.n_steps - sim.k))  # the look-ahead stops at t_f
    cand = candidate_plans(n_turns, horizon, sim.cfg.uav.turn_rate_max_rad_s, paths)[:, :h]
    scale = look_scale(sim)
    B, N = sim.batch, sim.n_agents
    u = np.zeros((B, N))
    gains = np.zeros((B, N, len(cand)))
    for b in range(B):
        for t in range(sim.n_teams):
            prev = np.zeros((sim.grid.ny, sim.grid.nx), dtype=np.int64)
            for j in np.flatnonzero(sim.layout.team_of_agent == t):
                qmap = sim.log_odds[b, sim.map_of_agent[j]]
                counts_of = []
                for c, uc in enumerate(cand):
                    path = path_of(sim, *sim.pos[b, j], sim.heading[b, j], uc)
                    own = look_counts(sim, path, t)
                    counts_of.append(own)
                    cells = own > 0
                    e0 = expected_uncertainty_cells(qmap[cells], prev[cells], scale[t], sim.p,
                                                    sim.q, sim.k_phi)
                    e1 = expected_uncertainty_cells(qmap[cells], prev[cells] + own[cells],
                                                    scale[t], sim.p, sim.q, sim.k_phi)
                    gains[b, j, c] = float((e0 - e1).sum())
                best = 0  # ties (within TIE_RTOL of the best so far) to the earlier candidate
                for c in range(1, len(cand)):
                    if gains[b, j, c] > gains[b, j, best] * (1 + np.sign(gains[b, j, best])
                                                             * TIE_RTOL):
                        best = c
                u[b, j] = cand[best, 0]
                prev += counts_of[best]
    return u, gains


class ReferenceGreedyPolicy(Policy):
    """The twin as a policy (same fallback as :class:`csc_baselines.greedy.GreedyPolicy`)."""

    name = "greedy-reference"

    def __init__(self, horizon: int = 6, n_turns: int = 5, paths: str = "constant"):
        self.horizon, self.n_turns, self.paths = horizon, n_turns, paths

    def act(self, sim, obs: Optional[np.ndarray] = None) -> np.ndarray:
        u, gains = greedy_reference(sim, self.horizon, self.n_turns, self.paths)
        lost = (gains == 0.0).all(axis=-1)
        if lost.any():
            _, centroid = sim.voronoi_moments()
            turn = exact_turn_rate(sim.pos, sim.heading, centroid, sim.dt,
                                   sim.cfg.uav.turn_rate_max_rad_s)
            u[lost] = turn[lost]
        return u
