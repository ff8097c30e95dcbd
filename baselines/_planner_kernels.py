"""Compiled (numba) local search of the team planner (:mod:`csc_baselines.planner`).

The plain twin is ``tests/reference_planner.py``; ``tests/test_planner.py`` holds the two equal.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from csc_baselines._greedy_kernels import expected_uncertainty_precomputed, plan_footprint_path, unicycle_move
from csc_env.core.sensing import footprint_index_range as _bbox  # cell range of a footprint (eq. 1)

__all__ = ["plan_value", "improve_team_plans", "team_move_values", "greedy_rollout", "value_table",
           "outcome_probability", "REL_TOL", "TABLE_LOOKS"]

#: A move is taken only if it raises the team's score by more than this fraction of it: equal
#: look sets summed in another order differ by rounding only.
REL_TOL = 1e-9


@njit(cache=True, inline="always")
def outcome_probability(qv, a, b):
    """The probability that a cell of map log-odds ``qv`` holds a target, which weighs its looks'
    outcomes in ``E[phi_c | n]``: ``1 / (1 + exp(a + b qv))``. With ``a = 0, b = 1`` it is the
    map's own ``P`` (``planner_belief: map``); :func:`csc_baselines.planner.belief_calibration`
    gives the ``a`` (per cell) and ``b`` of ``planner_belief: targets``.
    """
    return 1.0 / (1.0 + math.exp(a + b * qv))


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
               p, q, cal_a, cal_b):
    """``sum_c E[phi_c | 0] - E[phi_c | counts_c]`` over the ``touched`` cells (module doc of
    :mod:`csc_baselines.planner`): the expected uncertainty a team's looks remove, a cell's
    looks positive with the probability of :func:`outcome_probability`."""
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
        prob = outcome_probability(qv, cal_a[iy, ix], cal_b)
        g += math.exp(-k_phi * abs(qv)) - expected_uncertainty_precomputed(qv, prob, n, v_miss, c_slope, k_phi,
                                                     pow_p[n], pow_q[n], rp, rq, ratio_pos,
                                                     ratio_neg)
    return g


@njit(cache=True, inline="always")
def _row_range(x, ddy, r2, xa, xb, dx):
    """The cells ``[a, e)`` of a footprint row at ``ddy`` from the centre that can lie within
    ``R_s`` of ``x`` (one spare each side; the exact test decides), as in
    ``csc_env.core.sensing.footprint``; empty if the row misses the disc."""
    rem = r2 - ddy * ddy
    if rem < 0.0:
        return 0, 0
    hw = math.sqrt(rem)
    return (max(xa, int(math.floor((x - hw) / dx - 0.5))),
            min(xb, int(math.floor((x + hw) / dx - 0.5)) + 2))


@njit(cache=True)
def _add_path(path, s0, s1, rect, dx, dy, r, r2, sign, delta, touched, n_touched, seen):
    """Add ``sign`` to ``delta`` for every look of ``path[s0:s1]`` in ``rect`` (eq. 1); cells
    first seen (``seen`` flag) are appended to ``touched``. Returns the new ``n_touched``."""
    for s in range(s0, s1):
        x = path[s, 0]
        y = path[s, 1]
        ix0, ix1 = _bbox(x, rect[0], rect[1], dx, r)
        iy0, iy1 = _bbox(y, rect[2], rect[3], dy, r)
        for iy in range(iy0, iy1):
            ddy = (iy + 0.5) * dy - y
            a, e = _row_range(x, ddy, r2, ix0, ix1, dx)
            for ix in range(a, e):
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
def _count_path(path, s0, s1, rect, dx, dy, r, r2, counts):
    """Add one look to ``counts`` for every look of ``path[s0:s1]`` in ``rect``."""
    for s in range(s0, s1):
        x = path[s, 0]
        y = path[s, 1]
        ix0, ix1 = _bbox(x, rect[0], rect[1], dx, r)
        iy0, iy1 = _bbox(y, rect[2], rect[3], dy, r)
        for iy in range(iy0, iy1):
            ddy = (iy + 0.5) * dy - y
            a, e = _row_range(x, ddy, r2, ix0, ix1, dx)
            for ix in range(a, e):
                ddx = (ix + 0.5) * dx - x
                if ddx * ddx + ddy * ddy <= r2:
                    counts[iy, ix] += 1


@njit(cache=True, inline="always")
def _fly(states, path, plan, s0, s1, step, dt, width, height, reflect):
    """Fly steps ``s0 .. s1 - 1`` of ``plan`` from ``states[s0] = (x, y, psi)``: the state
    after step ``s`` into ``states[s + 1]``, its position into ``path[s]``."""
    x = states[s0, 0]
    y = states[s0, 1]
    psi = states[s0, 2]
    for s in range(s0, s1):
        x, y, psi = unicycle_move(x, y, psi, plan[s], step, dt, width, height, reflect)
        states[s + 1, 0] = x
        states[s + 1, 1] = y
        states[s + 1, 2] = psi
        path[s, 0] = x
        path[s, 1] = y


@njit(cache=True)
def _fill_value(iy, ix, n, log_odds, rect, table, v_miss, c_slope, k_phi, pow_p, pow_q, rp, rq,
                ratio_pos, ratio_neg, cal_a, cal_b):
    """``E[phi_c | n]`` of cell ``(iy, ix)``, kept in ``table[iy - rect[2], ix - rect[0], n]``
    if ``n`` is within its last axis (the search's look-ups read the table first: the map does
    not change during a search, so each value is computed once)."""
    qv = log_odds[iy, ix]
    prob = outcome_probability(qv, cal_a[iy, ix], cal_b)
    v = expected_uncertainty_precomputed(qv, prob, n, v_miss, c_slope, k_phi, pow_p[n], pow_q[n], rp, rq, ratio_pos,
                  ratio_neg)
    if n < table.shape[2]:
        table[iy - rect[2], ix - rect[0], n] = v
    return v


#: Looks per cell whose expectations :func:`improve_team_plans` keeps (more are computed
#: each time they are needed).
TABLE_LOOKS = 32


def value_table(rect: np.ndarray) -> tuple:
    """An empty table of ``E[phi_c | n]`` for the cells of ``rect`` (``[ix0, ix1, iy0, iy1]``)
    to pass to :func:`improve_team_plans` (and back at the next step): ``(table (ny, nx,
    TABLE_LOOKS), table_q (ny, nx))``, ``table_q`` the log-odds each row was computed on."""
    shape = (max(int(rect[3] - rect[2]), 0), max(int(rect[1] - rect[0]), 0))
    return np.full(shape + (TABLE_LOOKS,), -1.0), np.full(shape, np.nan)


@njit(cache=True)
def _refresh_table(log_odds, rect, table, table_q):
    """Forget the kept ``E[phi_c | n]`` of every cell of ``rect`` whose log-odds are no longer
    those its row was computed on (observed since, or never computed)."""
    for ly in range(max(rect[3] - rect[2], 0)):
        for lx in range(max(rect[1] - rect[0], 0)):
            qv = log_odds[rect[2] + ly, rect[0] + lx]
            if table_q[ly, lx] != qv:
                table_q[ly, lx] = qv
                for j in range(table.shape[2]):
                    table[ly, lx, j] = -1.0


@njit(cache=True)
def improve_team_plans(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed, dt,
                       width, height, reflect, levels, blocks, sweeps, p, q, inc_hit,
                       inc_miss, scale, k_phi, table, table_q, cal_a, cal_b):
    """Local search on one team's plans; returns the team's score after it (the search of
    :func:`_search_team_plans`, no move values recorded)."""
    return _search_team_plans(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed,
                              dt, width, height, reflect, levels, blocks, sweeps, p, q, inc_hit,
                              inc_miss, scale, k_phi, table, table_q, cal_a, cal_b,
                              np.empty((0, 0)))


@njit(cache=True)
def team_move_values(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed, dt,
                     width, height, reflect, levels, block, p, q, inc_hit, inc_miss, scale,
                     k_phi, table, table_q, cal_a, cal_b):
    """``(Nt, len(levels))``: for each member ``m`` and level ``u``, the change of the team's
    score (:func:`improve_team_plans`'s) if ``plans[m, :block]`` were set to ``u``, the rest of
    every plan kept (member ``m``'s tail flown on from where the block leaves it); 0 where the
    block already is ``u``. ``plans`` is not changed: the values of the first move that the
    search weighs, at the plans it ends on."""
    gains = np.zeros((pos.shape[0], levels.shape[0]))
    _search_team_plans(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed, dt,
                       width, height, reflect, levels, np.array([block], dtype=np.int64), 0, p, q,
                       inc_hit, inc_miss, scale, k_phi, table, table_q, cal_a, cal_b, gains)
    return gains


@njit(cache=True)
def _search_team_plans(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed, dt,
                       width, height, reflect, levels, blocks, sweeps, p, q, inc_hit,
                       inc_miss, scale, k_phi, table, table_q, cal_a, cal_b, gains):
    """Local search on one team's plans; returns the team's score after it.

    ``plans (Nt, >= horizon)`` (turn rates, changed in place): agent ``m`` flies
    ``plans[m, :horizon]`` from ``pos[m], heading[m]``. The score is the expected uncertainty
    removed from ``log_odds (ny, nx)`` (the team's map) over ``rect`` by all the team's looks
    (:func:`plan_value`, one look moving the map by ``scale`` times a full update). A move sets
    ``block`` consecutive steps of one agent's plan (blocks aligned at step 0) to one of
    ``levels``; for each block size of ``blocks`` in turn, each agent and each block, the best
    level is taken if it raises the score by more than :data:`REL_TOL`. ``sweeps`` repeats it.

    Incremental: a move on the block starting at step ``a`` changes the agent's path from
    ``a`` on only, so its gain is ``sum_c E[phi_c | n_c] - E[phi_c | n'_c]`` over the cells
    of the agent's old and new looks from ``a`` (``n`` the team's looks, ``n'`` with the
    agent's tail replaced). ``E[phi_c | n]`` is computed once per cell and look count and kept
    in ``table`` (:func:`value_table`, the team's ``rect``): a row stays valid while its cell's
    log-odds equal ``table_q``'s, so from step to step only the cells just observed are
    recomputed (the team's ``scale`` never changes). ``cal_a (ny, nx)``, ``cal_b``: what weighs a
    look's outcomes (:func:`outcome_probability`; fixed for a mission, so the table stays valid).

    ``gains (Nt, len(levels))``, when not empty: after the sweeps, one more pass over the block
    at step 0 of each member (the last block size) that moves nothing and records every level's
    gain (:func:`team_move_values`).
    """
    nt = pos.shape[0]
    ny, nx = log_odds.shape
    h1 = max(horizon, 1)
    r = math.sqrt(r2)
    step = speed * dt
    v_miss = scale * inc_miss
    c_slope = scale * (inc_hit - inc_miss)
    pow_p, pow_q, rp, rq, ratio_pos, ratio_neg = _constants(p, q, k_phi, c_slope,
                                                           nt * horizon + 1)
    cap = table.shape[2]
    _refresh_table(log_odds, rect, table, table_q)
    counts = np.zeros((ny, nx), dtype=np.int64)
    old = np.zeros((ny, nx), dtype=np.int64)     # the moved agent's looks from the block on
    new = np.zeros((ny, nx), dtype=np.int64)     # a trial's looks from the block on
    seen_old = np.zeros((ny, nx), dtype=np.bool_)
    seen_new = np.zeros((ny, nx), dtype=np.bool_)
    t_old = np.empty((ny * nx, 2), dtype=np.int64)
    t_new = np.empty((ny * nx, 2), dtype=np.int64)
    states = np.empty((nt, h1 + 1, 3))
    paths = np.empty((nt, h1, 2))
    c_states = np.empty((h1 + 1, 3))
    c_path = np.empty((h1, 2))
    trial = np.empty(h1)
    # the team's looks now
    n_all = 0
    for m in range(nt):
        states[m, 0, 0] = pos[m, 0]
        states[m, 0, 1] = pos[m, 1]
        states[m, 0, 2] = heading[m]
        _fly(states[m], paths[m], plans[m], 0, horizon, step, dt, width, height, reflect)
        n_all = _add_path(paths[m], 0, horizon, rect, dx, dy, r, r2, 1, counts, t_old, n_all,
                          seen_old)
    for e in range(n_all):
        seen_old[t_old[e, 0], t_old[e, 1]] = False
    score = plan_value(log_odds, counts, t_old, n_all, v_miss, c_slope, k_phi, pow_p, pow_q,
                       p, q, cal_a, cal_b)
    record = gains.shape[0] > 0
    for sw in range(sweeps + (1 if record else 0)):
        values = sw == sweeps  # the recording pass: block 0 of each member, nothing moved
        for bi in range(blocks.shape[0]):
            if values and bi < blocks.shape[0] - 1:
                continue
            size = blocks[bi]
            for m in range(nt):
                for a in range(0, horizon, size):
                    if values and a > 0:
                        break
                    b_end = min(horizon, a + size)
                    # the agent's looks from a on out of the team's: what they were worth
                    n_old = _add_path(paths[m], a, horizon, rect, dx, dy, r, r2, 1, old, t_old,
                                      0, seen_old)
                    lost = 0.0
                    for e in range(n_old):
                        iy = t_old[e, 0]
                        ix = t_old[e, 1]
                        n0 = counts[iy, ix]
                        n1 = n0 - old[iy, ix]
                        e0 = table[iy - rect[2], ix - rect[0], n0] if n0 < cap else -1.0
                        if e0 < 0.0:
                            e0 = _fill_value(iy, ix, n0, log_odds, rect, table, v_miss, c_slope,
                                             k_phi, pow_p, pow_q, rp, rq, ratio_pos, ratio_neg,
                                             cal_a, cal_b)
                        e1 = table[iy - rect[2], ix - rect[0], n1] if n1 < cap else -1.0
                        if e1 < 0.0:
                            e1 = _fill_value(iy, ix, n1, log_odds, rect, table, v_miss, c_slope,
                                             k_phi, pow_p, pow_q, rp, rq, ratio_pos, ratio_neg,
                                             cal_a, cal_b)
                        lost += e1 - e0
                        counts[iy, ix] = n1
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
                            if values:
                                gains[m, li] = 0.0
                            continue
                        for s in range(a, horizon):
                            trial[s] = plans[m, s]
                        for s in range(a, b_end):
                            trial[s] = u
                        c_states[a, 0] = states[m, a, 0]
                        c_states[a, 1] = states[m, a, 1]
                        c_states[a, 2] = states[m, a, 2]
                        _fly(c_states, c_path, trial, a, horizon, step, dt, width, height,
                             reflect)
                        n_new = _add_path(c_path, a, horizon, rect, dx, dy, r, r2, 1, new,
                                          t_new, 0, seen_new)
                        gain = -lost
                        for e in range(n_new):
                            iy = t_new[e, 0]
                            ix = t_new[e, 1]
                            n0 = counts[iy, ix]
                            n1 = n0 + new[iy, ix]
                            e0 = table[iy - rect[2], ix - rect[0], n0] if n0 < cap else -1.0
                            if e0 < 0.0:
                                e0 = _fill_value(iy, ix, n0, log_odds, rect, table, v_miss,
                                                 c_slope, k_phi, pow_p, pow_q, rp, rq,
                                                 ratio_pos, ratio_neg, cal_a, cal_b)
                            e1 = table[iy - rect[2], ix - rect[0], n1] if n1 < cap else -1.0
                            if e1 < 0.0:
                                e1 = _fill_value(iy, ix, n1, log_odds, rect, table, v_miss,
                                                 c_slope, k_phi, pow_p, pow_q, rp, rq,
                                                 ratio_pos, ratio_neg, cal_a, cal_b)
                            gain += e0 - e1
                            new[iy, ix] = 0
                            seen_new[iy, ix] = False
                        if values:
                            gains[m, li] = gain
                            continue
                        if gain > best_gain + REL_TOL * abs(score):
                            best_gain = gain
                            best_u = u
                            found = True
                    if found:
                        # take the move: the agent's new looks from a on into the team's
                        for s in range(a, b_end):
                            plans[m, s] = best_u
                        _fly(states[m], paths[m], plans[m], a, horizon, step, dt, width,
                             height, reflect)
                        _count_path(paths[m], a, horizon, rect, dx, dy, r, r2, counts)
                        score += best_gain
                    for e in range(n_old):
                        iy = t_old[e, 0]
                        ix = t_old[e, 1]
                        if not found:
                            counts[iy, ix] += old[iy, ix]
                        old[iy, ix] = 0
                        seen_old[iy, ix] = False
    return score


@njit(cache=True)
def greedy_rollout(pos, heading, plans, horizon, log_odds, rect, dx, dy, r2, speed, dt, width,
                   height, reflect, cands, look, p, q, inc_hit, inc_miss, scale, k_phi, table,
                   table_q, cal_a, cal_b):
    """A first plan for one team: greedy, flown forward on the expected map.

    Step by step to ``horizon``, each member in index order picks the candidate of ``cands
    (U, look)`` (turn-rate sequences) whose next ``look`` steps remove the most expected
    uncertainty given the looks already made by the team's plan so far and the candidate looks
    of the teammates before it at this step, and commits its first step (``plans[m, s]``).
    The expectations are read from and kept in the team's ``table`` (:func:`value_table`, as in
    :func:`improve_team_plans`): the map does not change during the rollout, and a team whose
    plans revisit cells asks for the same ``E[phi_c | n]`` at every step and candidate.
    """
    nt = pos.shape[0]
    ny, nx = log_odds.shape
    nu = cands.shape[0]
    r = math.sqrt(r2)
    v_miss = scale * inc_miss
    c_slope = scale * (inc_hit - inc_miss)
    pow_p, pow_q, rp, rq, ratio_pos, ratio_neg = _constants(p, q, k_phi, c_slope,
                                                           nt * (horizon + look) + 1)
    cap = table.shape[2]
    _refresh_table(log_odds, rect, table, table_q)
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
            best = 0.0
            best_c = 0
            for c in range(nu):
                plan_footprint_path(xs[m], ys[m], psis[m], cands[c], h, speed, dt, width,
                                    height, reflect, path)
                n_t = _add_path(path, 0, h, rect, dx, dy, r, r2, 1, delta, touched, 0,
                                seen)
                g = 0.0
                for e in range(n_t):
                    iy = touched[e, 0]
                    ix = touched[e, 1]
                    n0 = counts[iy, ix] + windows[iy, ix]
                    n1 = n0 + delta[iy, ix]
                    e0 = table[iy - rect[2], ix - rect[0], n0] if n0 < cap else -1.0
                    if e0 < 0.0:
                        e0 = _fill_value(iy, ix, n0, log_odds, rect, table, v_miss, c_slope,
                                         k_phi, pow_p, pow_q, rp, rq, ratio_pos, ratio_neg,
                                         cal_a, cal_b)
                    e1 = table[iy - rect[2], ix - rect[0], n1] if n1 < cap else -1.0
                    if e1 < 0.0:
                        e1 = _fill_value(iy, ix, n1, log_odds, rect, table, v_miss, c_slope,
                                         k_phi, pow_p, pow_q, rp, rq, ratio_pos, ratio_neg,
                                         cal_a, cal_b)
                    g += e0 - e1
                    delta[iy, ix] = 0
                    seen[iy, ix] = False
                # the first candidate is the best so far whatever its gain (the world's belief
                # expects a look to raise the uncertainty of a cell near its prior's peak)
                if c == 0 or g > best + REL_TOL * abs(best):
                    best = g
                    best_c = c
                    for t in range(h):
                        best_path[m, t, 0] = path[t, 0]
                        best_path[m, t, 1] = path[t, 1]
            plans[m, s] = cands[best_c, 0]
            n_w = _add_path(best_path[m], 0, h, rect, dx, dy, r, r2, 1, windows,
                            w_touched, n_w, w_seen)
        for e in range(n_w):
            windows[w_touched[e, 0], w_touched[e, 1]] = 0
            w_seen[w_touched[e, 0], w_touched[e, 1]] = False
        for m in range(nt):
            xs[m], ys[m], psis[m] = unicycle_move(xs[m], ys[m], psis[m], plans[m, s], step, dt, width,
                                          height, reflect)
            step_pt[0, 0] = xs[m]
            step_pt[0, 1] = ys[m]
            n_t = _add_path(step_pt, 0, 1, rect, dx, dy, r, r2, 1, counts, touched, 0,
                            seen)
            for e in range(n_t):
                seen[touched[e, 0], touched[e, 1]] = False
