"""Compiled (numba) local search of the team planner (:mod:`csc_baselines.planner`).

The plain twin is ``tests/reference_planner.py``; ``tests/test_planner.py`` holds the two equal.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from csc_baselines._greedy_kernels import expected_uncertainty_precomputed, plan_footprint_path, unicycle_move
from csc_env.core.sensing import footprint_index_range as _bbox  # cell range of a footprint (eq. 1)

__all__ = ["plan_value", "improve_team_plans", "greedy_rollout", "REL_TOL"]

#: A move is taken only if it raises the team's score by more than this fraction of it: equal
#: look sets summed in another order differ by rounding only.
REL_TOL = 1e-9


@njit(cache=True)
def _powers(base, n_max):
    out = np.empty(n_max + 1)
    out[0] = 1.0
    for n in range(1, n_max + 1):
        out[n] = out[n - 1] * base
    return out


@njit(cache=True)
def _constants(p, q, k_phi, c_slope, n_max):
    """The per-look constants of :func:`csc_baselines._greedy_kernels.expected_uncertainty_precomputed`: ``(1-p)^n`` and
    ``(1-q)^n`` up to ``n_max``, ``p/(1-p)``, ``q/(1-q)``, ``exp(-k_phi c)``, ``exp(k_phi c)``."""
    return (_powers(1.0 - p, n_max), _powers(1.0 - q, n_max), p / (1.0 - p), q / (1.0 - q),
            math.exp(-k_phi * c_slope), math.exp(k_phi * c_slope))


@njit(cache=True)
def plan_value(log_odds, counts, touched, n_touched, v_miss, c_slope, k_phi, pow_p, pow_q,
               p, q):
    """``sum_c E[phi_c | 0] - E[phi_c | counts_c]`` over the ``touched`` cells (module doc of
    :mod:`csc_baselines.planner`): the expected uncertainty a team's looks remove."""
    rp = p / (1.0 - p)
    rq = q / (1.0 - q)
    ratio_pos = math.exp(-k_phi * c_slope)
    ratio_neg = math.exp(k_phi * c_slope)
    g = 0.0
    for e in range(n_touched):
        iy = touched[e, 0]
        ix = touched[e, 1]
        qv = log_odds[iy, ix]
        n = counts[iy, ix]
        prob = 1.0 / (1.0 + math.exp(qv))
        g += math.exp(-k_phi * abs(qv)) - expected_uncertainty_precomputed(qv, prob, n, v_miss, c_slope, k_phi,
                                                     pow_p[n], pow_q[n], rp, rq, ratio_pos,
                                                     ratio_neg)
    return g


@njit(cache=True)
def _add_path(path, n_steps, rect, dx, dy, r, r2, sign, delta, touched, n_touched, seen):
    """Add ``sign`` to ``delta`` for every look of ``path`` in ``rect``; cells first seen
    (``seen`` stamp) are appended to ``touched``."""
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
                    if not seen[iy, ix]:
                        seen[iy, ix] = True
                        touched[n_touched, 0] = iy
                        touched[n_touched, 1] = ix
                        n_touched += 1
                    delta[iy, ix] += sign
    return n_touched


@njit(cache=True)
def improve_team_plans(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed, dt,
                       width, height, reflect, levels, blocks, sweeps, p, q, inc_hit,
                       inc_miss, scale, k_phi):
    """Local search on one team's plans; returns the team's score after it.

    ``plans (Nt, >= horizon)`` (turn rates, changed in place): agent ``m`` flies
    ``plans[m, :horizon]`` from ``pos[m], heading[m]``. The score is the expected uncertainty
    removed from ``log_odds (ny, nx)`` (the team's map) over ``rect`` by all the team's looks
    (:func:`plan_value`, one look moving the map by ``scale`` times a full update). A move sets
    ``block`` consecutive steps of one agent's plan (blocks aligned at step 0) to one of
    ``levels``; for each block size of ``blocks`` in turn, each agent and each block, the best
    level is taken if it raises the score by more than :data:`REL_TOL`. ``sweeps`` repeats it.
    """
    nt = pos.shape[0]
    ny, nx = log_odds.shape
    r = math.sqrt(r2)
    v_miss = scale * inc_miss
    c_slope = scale * (inc_hit - inc_miss)
    pow_p, pow_q, rp, rq, ratio_pos, ratio_neg = _constants(p, q, k_phi, c_slope,
                                                           nt * horizon + 1)
    counts = np.zeros((ny, nx), dtype=np.int64)
    delta = np.zeros((ny, nx), dtype=np.int64)
    seen = np.zeros((ny, nx), dtype=np.bool_)
    touched = np.empty((ny * nx, 2), dtype=np.int64)
    paths = np.empty((nt, max(horizon, 1), 2))
    cand = np.empty((max(horizon, 1), 2))
    trial = np.empty(max(horizon, 1))
    # the team's looks now
    n_all = 0
    for m in range(nt):
        plan_footprint_path(pos[m, 0], pos[m, 1], heading[m], plans[m], horizon, speed, dt,
                            width, height, reflect, paths[m])
        n_all = _add_path(paths[m], horizon, rect, dx, dy, r, r2, 1, counts, touched,
                          n_all, seen)
    for e in range(n_all):
        seen[touched[e, 0], touched[e, 1]] = False
    score = plan_value(log_odds, counts, touched, n_all, v_miss, c_slope, k_phi, pow_p, pow_q,
                       p, q)
    for _ in range(sweeps):
        for bi in range(blocks.shape[0]):
            size = blocks[bi]
            for m in range(nt):
                for a in range(0, horizon, size):
                    b_end = min(horizon, a + size)
                    best_gain = 0.0
                    best_u = 0.0
                    found = False
                    for li in range(levels.shape[0]):
                        u = levels[li]
                        same = True
                        for s in range(a, b_end):
                            if plans[m, s] != u:
                                same = False
                                break
                        if same:
                            continue
                        for s in range(horizon):
                            trial[s] = plans[m, s]
                        for s in range(a, b_end):
                            trial[s] = u
                        plan_footprint_path(pos[m, 0], pos[m, 1], heading[m], trial, horizon,
                                            speed, dt, width, height, reflect, cand)
                        n_t = _add_path(cand, horizon, rect, dx, dy, r, r2, 1, delta,
                                        touched, 0, seen)
                        n_t = _add_path(paths[m], horizon, rect, dx, dy, r, r2, -1,
                                        delta, touched, n_t, seen)
                        gain = 0.0
                        for e in range(n_t):
                            iy = touched[e, 0]
                            ix = touched[e, 1]
                            d = delta[iy, ix]
                            if d != 0:
                                qv = log_odds[iy, ix]
                                prob = 1.0 / (1.0 + math.exp(qv))
                                n0 = counts[iy, ix]
                                n1 = n0 + d
                                gain += (expected_uncertainty_precomputed(qv, prob, n0, v_miss, c_slope, k_phi,
                                                   pow_p[n0], pow_q[n0], rp, rq, ratio_pos,
                                                   ratio_neg)
                                         - expected_uncertainty_precomputed(qv, prob, n1, v_miss, c_slope, k_phi,
                                                     pow_p[n1], pow_q[n1], rp, rq, ratio_pos,
                                                     ratio_neg))
                            delta[iy, ix] = 0
                            seen[iy, ix] = False
                        if gain > best_gain + REL_TOL * abs(score):
                            best_gain = gain
                            best_u = u
                            found = True
                    if found:
                        # take the move: the agent's old looks out, the new ones in
                        for s in range(a, b_end):
                            plans[m, s] = best_u
                        n_t = _add_path(paths[m], horizon, rect, dx, dy, r, r2, -1,
                                        counts, touched, 0, seen)
                        plan_footprint_path(pos[m, 0], pos[m, 1], heading[m], plans[m],
                                            horizon, speed, dt, width, height, reflect,
                                            paths[m])
                        n_t = _add_path(paths[m], horizon, rect, dx, dy, r, r2, 1,
                                        counts, touched, n_t, seen)
                        for e in range(n_t):
                            seen[touched[e, 0], touched[e, 1]] = False
                        score += best_gain
    return score


@njit(cache=True)
def greedy_rollout(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed, dt, width,
                   height, reflect, cands, look, p, q, inc_hit, inc_miss, scale, k_phi):
    """A first plan for one team: greedy, flown forward on the expected map.

    Step by step to ``horizon``, each member in index order picks the candidate of ``cands
    (U, look)`` (turn-rate sequences) whose next ``look`` steps remove the most expected
    uncertainty given the looks already made by the team's plan so far and the candidate looks
    of the teammates before it at this step, and commits its first step (``plans[m, s]``).
    """
    nt = pos.shape[0]
    ny, nx = log_odds.shape
    nu = cands.shape[0]
    r = math.sqrt(r2)
    v_miss = scale * inc_miss
    c_slope = scale * (inc_hit - inc_miss)
    pow_p, pow_q, rp, rq, ratio_pos, ratio_neg = _constants(p, q, k_phi, c_slope,
                                                           nt * (horizon + look) + 1)
    counts = np.zeros((ny, nx), dtype=np.int64)    # committed looks + teammates' windows
    delta = np.zeros((ny, nx), dtype=np.int64)
    seen = np.zeros((ny, nx), dtype=np.bool_)
    touched = np.empty((ny * nx, 2), dtype=np.int64)
    windows = np.zeros((ny, nx), dtype=np.int64)
    w_touched = np.empty((ny * nx, 2), dtype=np.int64)
    w_seen = np.zeros((ny, nx), dtype=np.bool_)
    path = np.empty((max(look, 1), 2))
    best_path = np.empty((nt, max(look, 1), 2))
    step_pt = np.empty((1, 2))
    xs = pos[:, 0].copy()
    ys = pos[:, 1].copy()
    psis = heading.copy()
    step = speed * dt
    for s in range(horizon):
        h = min(look, horizon - s)
        n_w = 0
        for m in range(nt):
            best = -1.0
            best_c = 0
            for c in range(nu):
                plan_footprint_path(xs[m], ys[m], psis[m], cands[c], h, speed, dt, width,
                                    height, reflect, path)
                n_t = _add_path(path, h, rect, dx, dy, r, r2, 1, delta, touched, 0,
                                seen)
                g = 0.0
                for e in range(n_t):
                    iy = touched[e, 0]
                    ix = touched[e, 1]
                    qv = log_odds[iy, ix]
                    prob = 1.0 / (1.0 + math.exp(qv))
                    n0 = counts[iy, ix] + windows[iy, ix]
                    n1 = n0 + delta[iy, ix]
                    g += (expected_uncertainty_precomputed(qv, prob, n0, v_miss, c_slope, k_phi, pow_p[n0], pow_q[n0],
                                    rp, rq, ratio_pos, ratio_neg)
                          - expected_uncertainty_precomputed(qv, prob, n1, v_miss, c_slope, k_phi, pow_p[n1],
                                      pow_q[n1], rp, rq, ratio_pos, ratio_neg))
                    delta[iy, ix] = 0
                    seen[iy, ix] = False
                if g > best + REL_TOL * abs(best):
                    best = g
                    best_c = c
                    for t in range(h):
                        best_path[m, t, 0] = path[t, 0]
                        best_path[m, t, 1] = path[t, 1]
            plans[m, s] = cands[best_c, 0]
            n_w = _add_path(best_path[m], h, rect, dx, dy, r, r2, 1, windows,
                            w_touched, n_w, w_seen)
        for e in range(n_w):
            windows[w_touched[e, 0], w_touched[e, 1]] = 0
            w_seen[w_touched[e, 0], w_touched[e, 1]] = False
        for m in range(nt):
            xs[m], ys[m], psis[m] = unicycle_move(xs[m], ys[m], psis[m], plans[m, s], step, dt, width,
                                          height, reflect)
            step_pt[0, 0] = xs[m]
            step_pt[0, 1] = ys[m]
            n_t = _add_path(step_pt, 1, rect, dx, dy, r, r2, 1, counts, touched, 0,
                            seen)
            for e in range(n_t):
                seen[touched[e, 0], touched[e, 1]] = False
