"""Compiled (numba) inner loops of the simulation core.

Every kernel has a plain reference twin in ``tests/reference.py`` and a test holding the two
equal. Arrays carry the batch axis first: ``pos (B, N, 2)``, maps ``(B, M, ny, nx)``.

Random numbers: sensor observations use a counter-based generator: the uniform for agent ``i``
looking at cell ``(iy, ix)`` at step ``k`` is a fixed hash of ``(key, k, i, iy, ix)``, with
``key`` derived from the sensor seed through ``numpy.random.SeedSequence``. A mission's
observations therefore do not depend on how many copies run beside it, in which order agents
are processed, or which process runs it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "mix64",
    "uniform01",
    "sense_shared",
    "sense_per_agent",
    "voronoi_moments",
]

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2^-53


@njit(cache=True, inline="always")
def mix64(z):
    """SplitMix64 finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mixer."""
    z = (z + _GOLDEN)
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True, inline="always")
def uniform01(key, step, agent, cell):
    """Uniform in [0, 1) for (key, step, agent, cell): three chained SplitMix64 rounds."""
    h = mix64(key ^ np.uint64(step))
    h = mix64(h ^ np.uint64(agent))
    h = mix64(h ^ np.uint64(cell))
    return float(h >> _S11) * _INV53


@njit(cache=True)
def _bbox(x, lo_idx, hi_idx, d, r):
    """Cell index range [a, b) whose centres can lie within ``r`` of ``x``, clipped to [lo, hi)."""
    a = int(math.ceil((x - r) / d - 0.5))
    b = int(math.floor((x + r) / d - 0.5)) + 1
    if a < lo_idx:
        a = lo_idx
    if b > hi_idx:
        b = hi_idx
    return a, b


@njit(cache=True)
def sense_shared(step, keys, pos, team_of_agent, rects, dx, dy, r2, target_id, p, q,
                 inc_hit, inc_miss, scale, k_phi, log_odds, phi, team_phi_sum, first_sight, looks):
    """Sense, fuse and update the uncertainty for teams that share one map (fast path).

    With every member of a team in communication range, consensus (eq. 5) leaves all maps of the
    team equal and ``Q_team += (1/N_t) sum_j v_j``; ``sum`` fusion gives ``Q_team += sum_j v_j``.
    Teams own disjoint sub-areas and observe only their own, so one ``(ny, nx)`` map per copy
    holds every team's map on its own sub-area. Per look (eq. 4): ``v = ln(q/p)`` if ``Z = 1``,
    ``ln((1-q)/(1-p))`` if ``Z = 0``; ``Z ~ Bernoulli(p)`` on a target cell, ``Bernoulli(q)``
    elsewhere, for every cell whose centre lies within ``R_s`` (eq. 1).

    Args:
        step: step index ``k >= 1`` of these observations.
        keys: ``(B,)`` uint64 sensor keys.
        pos: ``(B, N, 2)`` positions after the move.
        team_of_agent: ``(N,)``.
        rects: ``(T, 4)`` team domains ``[ix0, ix1, iy0, iy1]``.
        r2: ``R_s ** 2``.
        target_id: ``(B, ny, nx)`` index of the target in a cell, -1 for none.
        inc_hit, inc_miss: ``ln(q/p)`` and ``ln((1-q)/(1-p))``.
        scale: ``(T,)`` factor on each increment: ``1/N_t`` (consensus) or 1 (sum).
        log_odds: ``(B, ny, nx)`` ``Q``, updated in place.
        phi: ``(B, ny, nx)`` uncertainty ``exp(-k_phi |Q|)`` (eq. 6), updated in place.
        team_phi_sum: ``(B, T)`` summed uncertainty over each team's domain, updated in place.
        first_sight: ``(B, n_targets)`` step of the first ``Z = 1`` on each target, -1 if none.
        looks: ``(B, N)`` int, set to the number of cells each agent observed this step.
    """
    nb, na = pos.shape[0], pos.shape[1]
    r = math.sqrt(r2)
    for b in range(nb):
        key = keys[b]
        nx = log_odds.shape[2]
        for i in range(na):
            t = team_of_agent[i]
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            ix0, ix1 = _bbox(x, rects[t, 0], rects[t, 1], dx, r)
            iy0, iy1 = _bbox(y, rects[t, 2], rects[t, 3], dy, r)
            s = scale[t]
            n_look = 0
            for iy in range(iy0, iy1):
                ddy = (iy + 0.5) * dy - y
                for ix in range(ix0, ix1):
                    ddx = (ix + 0.5) * dx - x
                    if ddx * ddx + ddy * ddy <= r2:
                        n_look += 1
                        tid = target_id[b, iy, ix]
                        u = uniform01(key, step, i, iy * nx + ix)
                        if u < (p if tid >= 0 else q):
                            log_odds[b, iy, ix] += s * inc_hit
                            if tid >= 0 and first_sight[b, tid] < 0:
                                first_sight[b, tid] = step
                        else:
                            log_odds[b, iy, ix] += s * inc_miss
            looks[b, i] = n_look
        # uncertainty of the cells just observed; a cell seen twice gives a zero second delta
        for i in range(na):
            t = team_of_agent[i]
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            ix0, ix1 = _bbox(x, rects[t, 0], rects[t, 1], dx, r)
            iy0, iy1 = _bbox(y, rects[t, 2], rects[t, 3], dy, r)
            acc = 0.0
            for iy in range(iy0, iy1):
                ddy = (iy + 0.5) * dy - y
                for ix in range(ix0, ix1):
                    ddx = (ix + 0.5) * dx - x
                    if ddx * ddx + ddy * ddy <= r2:
                        new = math.exp(-k_phi * abs(log_odds[b, iy, ix]))
                        acc += new - phi[b, iy, ix]
                        phi[b, iy, ix] = new
            team_phi_sum[b, t] += acc


@njit(cache=True)
def sense_per_agent(step, keys, pos, team_of_agent, rects, dx, dy, r2, target_id, p, q,
                    inc_hit, inc_miss, increments, first_sight, looks):
    """Draw every agent's looks and write its increments ``v_i`` (eq. 4) into ``increments``.

    The general path (finite communication range, or no fusion): fusion is done afterwards on
    whole maps. ``increments`` is ``(B, N, ny, nx)`` and must be zero on entry.
    The random draws are the same as in :func:`sense_shared`; ``looks`` as there.
    """
    nb, na = pos.shape[0], pos.shape[1]
    r = math.sqrt(r2)
    nx = increments.shape[3]
    for b in range(nb):
        key = keys[b]
        for i in range(na):
            t = team_of_agent[i]
            x = pos[b, i, 0]
            y = pos[b, i, 1]
            ix0, ix1 = _bbox(x, rects[t, 0], rects[t, 1], dx, r)
            iy0, iy1 = _bbox(y, rects[t, 2], rects[t, 3], dy, r)
            n_look = 0
            for iy in range(iy0, iy1):
                ddy = (iy + 0.5) * dy - y
                for ix in range(ix0, ix1):
                    ddx = (ix + 0.5) * dx - x
                    if ddx * ddx + ddy * ddy <= r2:
                        n_look += 1
                        tid = target_id[b, iy, ix]
                        u = uniform01(key, step, i, iy * nx + ix)
                        if u < (p if tid >= 0 else q):
                            increments[b, i, iy, ix] += inc_hit
                            if tid >= 0 and first_sight[b, tid] < 0:
                                first_sight[b, tid] = step
                        else:
                            increments[b, i, iy, ix] += inc_miss
            looks[b, i] = n_look


@njit(cache=True)
def voronoi_moments(pos, phi, map_of_agent, members, n_members, rects, dx, dy,
                    mass, sum_x, sum_y):
    """Voronoi masses and first moments of every agent's cell (eqs. 8-9), brute force.

    Each team's domain cells are assigned to the team's nearest agent (ties to the lower agent
    index); agent ``j`` accumulates ``phi`` of its own map ``map_of_agent[j]`` over its cell.
    Outputs (zeroed here): ``mass[b, j] = sum phi`` (without the cell area ``delta``),
    ``sum_x``, ``sum_y`` the ``phi``-weighted sums of the cell centres.
    """
    nb = pos.shape[0]
    nt = rects.shape[0]
    mass[:] = 0.0
    sum_x[:] = 0.0
    sum_y[:] = 0.0
    for b in range(nb):
        for t in range(nt):
            nm = n_members[t]
            for iy in range(rects[t, 2], rects[t, 3]):
                yc = (iy + 0.5) * dy
                for ix in range(rects[t, 0], rects[t, 1]):
                    xc = (ix + 0.5) * dx
                    best = -1
                    bd = np.inf
                    for m in range(nm):
                        j = members[t, m]
                        ex = xc - pos[b, j, 0]
                        ey = yc - pos[b, j, 1]
                        d = ex * ex + ey * ey
                        if d < bd:
                            bd = d
                            best = j
                    w = phi[b, map_of_agent[best], iy, ix]
                    mass[b, best] += w
                    sum_x[b, best] += w * xc
                    sum_y[b, best] += w * yc
