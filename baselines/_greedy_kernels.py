"""Compiled (numba) inner loop of the greedy expected-information-gain planner.

The plain twin is ``tests/reference_greedy.py``; ``tests/test_greedy.py`` holds the two equal.
See :mod:`csc_baselines.greedy` for the model.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from csc_env.core.sensing import footprint_index_range as _bbox  # cell range of a footprint (eq. 1)

__all__ = ["expected_uncertainty", "plan_footprint_path", "greedy_turn_rates", "TIE_RTOL"]

#: Scores within this relative distance of the best so far are ties (kept by the earlier
#: candidate): equal look sets summed in another order differ by rounding only.
TIE_RTOL = 1e-9


@njit(cache=True)
def expected_uncertainty(log_odds, n, scale, inc_hit, inc_miss, p, q, k_phi):
    """Expected ``phi`` of one cell after ``n`` more looks (eqs. 1, 4, 5, 6).

    With the map's own belief ``P = 1 / (1 + exp(Q))`` that the cell holds a target, ``k`` of the
    ``n`` looks are positive with probability ``P Binom(k; n, p) + (1 - P) Binom(k; n, q)``, and
    the map then reads ``Q' = Q + s (k ln(q/p) + (n - k) ln((1-q)/(1-p)))``, with ``s`` the
    fusion's factor on a look (``1/N`` for consensus). Returns
    ``sum_k [P Binom(k; n, p) + (1 - P) Binom(k; n, q)] exp(-k_phi |Q'|)``.
    """
    if n == 0:
        return math.exp(-k_phi * abs(log_odds))
    prob = 1.0 / (1.0 + math.exp(log_odds))
    c = scale * (inc_hit - inc_miss)
    return expected_uncertainty_precomputed(log_odds, prob, n, scale * inc_miss, c, k_phi, (1.0 - p) ** n,
                     (1.0 - q) ** n, p / (1.0 - p), q / (1.0 - q), math.exp(-k_phi * c),
                     math.exp(k_phi * c))


@njit(cache=True, inline="always")
def expected_uncertainty_precomputed(log_odds, prob, n, v_miss, c, k_phi, bp, bq, rp, rq, ratio_pos, ratio_neg):
    """:func:`expected_uncertainty` with its constants precomputed: ``v_miss = s ln((1-q)/(1-p))``,
    ``c = s (ln(q/p) - ln((1-q)/(1-p)))``, ``bp = (1-p)^n``, ``bq = (1-q)^n``,
    ``rp = p/(1-p)``, ``rq = q/(1-q)``, ``ratio_pos = exp(-k_phi c)``, ``ratio_neg = exp(k_phi c)``.

    ``Q_k = Q + n v_miss + k c`` falls with ``k`` (``c < 0``), so ``phi_k`` is a geometric
    sequence on each side of ``Q = 0``: at most two exponentials per cell instead of ``n + 1``.
    """
    qk = log_odds + n * v_miss
    e = math.exp(-k_phi * abs(qk))
    positive = qk >= 0.0
    total = 0.0
    for k in range(n + 1):
        total += (prob * bp + (1.0 - prob) * bq) * e
        f = (n - k) / (k + 1.0)
        bp *= f * rp
        bq *= f * rq
        qk += c
        if positive:
            if qk >= 0.0:
                e *= ratio_pos
            else:
                positive = False
                e = math.exp(k_phi * qk)
        else:
            e *= ratio_neg
    return total


@njit(cache=True, inline="always")
def unicycle_move(x, y, psi, u, step, dt, width, height, reflect):
    """One step of the unicycle with reflection, exactly as :func:`csc_env.core.kinematics.unicycle_step`."""
    psi = psi + u * dt
    nxp = x + step * math.cos(psi)
    nyp = y + step * math.sin(psi)
    if reflect:
        for _ in range(2):
            out_x = nxp < 0.0 or nxp > width
            out_y = nyp < 0.0 or nyp > height
            if not (out_x or out_y):
                break
            if out_x:
                psi = math.pi - psi
            if out_y:
                psi = -psi
            nxp = x + step * math.cos(psi)
            nyp = y + step * math.sin(psi)
    psi = (psi + math.pi) % (2.0 * math.pi) - math.pi
    return nxp, nyp, psi


@njit(cache=True)
def plan_footprint_path(x, y, psi, plan, n_steps, speed, dt, width, height, reflect, out):
    """Positions ``out[s] = (x, y)`` after ``s + 1`` steps of turn rates ``plan[0..s]``."""
    step = speed * dt
    for s in range(n_steps):
        x, y, psi = unicycle_move(x, y, psi, plan[s], step, dt, width, height, reflect)
        out[s, 0] = x
        out[s, 1] = y


@njit(cache=True)
def _count_looks(path, n_steps, rect, dx, dy, r, r2, cnt, touched, n_touched):
    """Add one look to every cell of the team's domain within ``R_s`` of each path point;
    cells reaching a count of 1 are appended to ``touched``. Returns the new ``n_touched``."""
    for s in range(n_steps):
        x = path[s, 0]
        y = path[s, 1]
        ix0, ix1 = _bbox(x, rect[0], rect[1], dx, r)
        iy0, iy1 = _bbox(y, rect[2], rect[3], dy, r)
        for iy in range(iy0, iy1):
            ddy = (iy + 0.5) * dy - y
            for ix in range(ix0, ix1):
                ddx = (ix + 0.5) * dx - x
                if ddx * ddx + ddy * ddy <= r2:
                    if cnt[iy, ix] == 0:
                        touched[n_touched, 0] = iy
                        touched[n_touched, 1] = ix
                        n_touched += 1
                    cnt[iy, ix] += 1
    return n_touched


@njit(cache=True)
def greedy_turn_rates(pos, heading, log_odds, map_of_agent, members, n_members, rects,
                      dx, dy, r2, speed, dt, width, height, reflect, plans, horizon,
                      p, q, inc_hit, inc_miss, scale, k_phi, turn_rates, gains):
    """Every agent's greedy turn rate (see :mod:`csc_baselines.greedy`).

    Teams are planned independently; within a team, agents in index order. Agent ``j`` scores
    each candidate plan ``c`` (a turn-rate sequence) by the expected drop of uncertainty over
    its team's domain, ``sum_cells E[phi | n_prev] - E[phi | n_prev + n_own(c)]`` on its map
    ``log_odds[b, map_of_agent[j]]``, where ``n_own`` counts the looks of its ``horizon``-step
    path and ``n_prev`` those of the paths already chosen by its teammates;
    it takes the candidate with the largest score (ties, within ``TIE_RTOL``, to the earlier
    candidate).

    Args:
        pos, heading: ``(B, N, 2)``, ``(B, N)``; log_odds ``(B, M, ny, nx)``.
        map_of_agent: ``(N,)``; members ``(T, max_team)`` (padded -1); n_members ``(T,)``;
        rects: ``(T, 4)`` ``[ix0, ix1, iy0, iy1]``.
        r2: ``R_s ** 2``; speed, dt; width, height (m); reflect: boundary mode.
        plans: ``(U, H)`` candidate turn-rate sequences (rad/s, within ``psi_dot_max``), in the
            order of preference for ties; the agent flies ``plans[c, 0]`` of the best.
        horizon: look-ahead steps (``1 <= horizon <= H``).
        scale: ``(T,)`` fusion factor on one look.
        turn_rates: ``(B, N)`` output; gains: ``(B, N, U)`` output (each candidate's score).
    """
    nb = pos.shape[0]
    nt = rects.shape[0]
    ny = log_odds.shape[2]
    nx = log_odds.shape[3]
    nu = plans.shape[0]
    r = math.sqrt(r2)
    cnt_prev = np.zeros((ny, nx), dtype=np.int64)
    cnt_own = np.zeros((ny, nx), dtype=np.int64)
    touched_own = np.empty((ny * nx, 2), dtype=np.int64)
    touched_team = np.empty((ny * nx, 2), dtype=np.int64)
    paths = np.empty((nu, max(horizon, 1), 2))
    cache = np.empty((ny, nx, max(horizon, 1) + 1))
    cell_prob = np.empty((ny, nx))
    # (1-p)^n, (1-q)^n up to the most looks a cell can get from one team's paths
    n_max = members.shape[1] * horizon + 1
    pow_p = np.empty(n_max + 1)
    pow_q = np.empty(n_max + 1)
    pow_p[0] = 1.0
    pow_q[0] = 1.0
    for n in range(1, n_max + 1):
        pow_p[n] = pow_p[n - 1] * (1.0 - p)
        pow_q[n] = pow_q[n - 1] * (1.0 - q)
    rp = p / (1.0 - p)
    rq = q / (1.0 - q)
    stamp = np.empty((ny, nx), dtype=np.int64)
    for b in range(nb):
        stamp[:] = -1
        for t in range(nt):
            rect = rects[t]
            v_miss = scale[t] * inc_miss
            c_slope = scale[t] * (inc_hit - inc_miss)
            ratio_pos = math.exp(-k_phi * c_slope)
            ratio_neg = math.exp(k_phi * c_slope)
            n_team = 0
            for m in range(n_members[t]):
                j = members[t, m]
                mp = map_of_agent[j]
                best = -np.inf
                best_c = 0
                for c in range(nu):
                    path = paths[c]
                    plan_footprint_path(pos[b, j, 0], pos[b, j, 1], heading[b, j], plans[c],
                                        horizon, speed, dt, width, height, reflect, path)
                    n_own = _count_looks(path, horizon, rect, dx, dy, r, r2, cnt_own,
                                         touched_own, 0)
                    g = 0.0
                    for e in range(n_own):
                        iy = touched_own[e, 0]
                        ix = touched_own[e, 1]
                        n_add = cnt_own[iy, ix]
                        # E[phi | n_prev + m] once per agent, cell and m: the candidates'
                        # footprints overlap
                        if stamp[iy, ix] != j:
                            stamp[iy, ix] = j
                            qv = log_odds[b, mp, iy, ix]
                            prob = 1.0 / (1.0 + math.exp(qv))
                            cell_prob[iy, ix] = prob
                            n0 = cnt_prev[iy, ix]
                            cache[iy, ix, 0] = expected_uncertainty_precomputed(qv, prob, n0, v_miss, c_slope, k_phi,
                                                         pow_p[n0], pow_q[n0], rp, rq,
                                                         ratio_pos, ratio_neg)
                            for mm in range(1, horizon + 1):
                                cache[iy, ix, mm] = -1.0
                        e = cache[iy, ix, n_add]
                        if e < 0.0:
                            n1 = cnt_prev[iy, ix] + n_add
                            e = expected_uncertainty_precomputed(log_odds[b, mp, iy, ix], cell_prob[iy, ix], n1, v_miss,
                                          c_slope, k_phi, pow_p[n1], pow_q[n1], rp, rq,
                                          ratio_pos, ratio_neg)
                            cache[iy, ix, n_add] = e
                        g += cache[iy, ix, 0] - e
                        cnt_own[iy, ix] = 0
                    gains[b, j, c] = g
                    # equal footprints give equal scores up to rounding: those are ties, kept
                    # by the earlier (straighter) candidate
                    if c == 0 or g > best + TIE_RTOL * abs(best):
                        best = g
                        best_c = c
                turn_rates[b, j] = plans[best_c, 0]
                n_team = _count_looks(paths[best_c], horizon, rect, dx, dy, r, r2, cnt_prev,
                                      touched_team, n_team)
            for e in range(n_team):
                cnt_prev[touched_team[e, 0], touched_team[e, 1]] = 0
