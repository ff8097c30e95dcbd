"""Sensing (eqs. 1, 4), the fully connected fusion (eq. 5) and the uncertainty (eq. 6).

Both kernels walk the same looks: agent ``i`` observes every cell of its team's sub-area whose
centre lies within ``R_s`` (eq. 1, :func:`footprint`), drawing ``Z ~ Bernoulli(p)`` on a target
cell and ``Bernoulli(q)`` elsewhere from the counter-based generator (:mod:`.rng`,
:func:`observe`). A look adds ``v = ln(q/p)`` if ``Z = 1`` and ``ln((1-q)/(1-p))`` if ``Z = 0``
to the log-odds ``Q`` (eq. 4).

* :func:`sense_shared`: teams that share one map (the paper's fully connected consensus or
  ``sum``), fused and ``phi``-updated look by look;
* :func:`sense_per_agent`: the looks into per-agent increment maps, fused afterwards by
  :class:`~csc_env.core.Simulation` (finite range, or no fusion);
* :func:`look_credit`: after a step, what each agent's looks of that step removed from its team's
  map (the difference reward, :meth:`~csc_env.core.Simulation.difference_credit`).
"""

from __future__ import annotations

import math

import numpy as np

from csc_env.core._jit import inline, kernel
from csc_env.core.rng import agent_stream, cell_uniform

__all__ = ["footprint", "observe", "sense_shared", "sense_per_agent", "look_credit"]


@inline
def footprint_index_range(c, lo, hi, d, r):
    """Cell index range ``[a, b)`` whose centres ``(a + 0.5) d`` can lie within ``r`` of ``c``,
    clipped to ``[lo, hi)``."""
    a = max(lo, int(math.ceil((c - r) / d - 0.5)))
    b = min(hi, int(math.floor((c + r) / d - 0.5)) + 1)
    return a, b


@inline
def footprint(x, y, ix0, ix1, iy0, iy1, dx, dy, r2, cells_y, cells_x):
    """Eq. 1: the cells of ``[ix0, ix1) x [iy0, iy1)`` whose centre is within ``R_s`` of
    ``(x, y)``, ``(ix + .5) dx - x)^2 + ((iy + .5) dy - y)^2 <= R_s^2``, row-major into
    ``cells_y``, ``cells_x``; returns their number."""
    r = math.sqrt(r2)
    ya, yb = footprint_index_range(y, iy0, iy1, dy, r)
    xa, xb = footprint_index_range(x, ix0, ix1, dx, r)
    n = 0
    for iy in range(ya, yb):
        ddy = (iy + 0.5) * dy - y
        rem = r2 - ddy * ddy
        if rem < 0.0:
            continue
        # the row's cells that can be within R_s (one spare each side; the exact test decides)
        hw = math.sqrt(rem)
        a = max(xa, int(math.floor((x - hw) / dx - 0.5)))
        e = min(xb, int(math.floor((x + hw) / dx - 0.5)) + 2)
        for ix in range(a, e):
            ddx = (ix + 0.5) * dx - x
            if ddx * ddx + ddy * ddy <= r2:
                cells_y[n] = iy
                cells_x[n] = ix
                n += 1
    return n


@inline
def observe(h, cell, target, p, q):
    """``Z`` of one look (eq. 4's sensor model): ``u < p`` on a target cell, ``u < q``
    elsewhere, ``u`` the cell's uniform of the agent's stream ``h``."""
    return cell_uniform(h, cell) < (p if target >= 0 else q)


@inline
def _footprint_buffers(r2, dx, dy):
    """Room for the largest footprint: ``(2 R_s / d + 2)`` cells per axis."""
    r = math.sqrt(r2)
    n = (int(2.0 * r / dx) + 2) * (int(2.0 * r / dy) + 2)
    return np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)


@inline
def _phi_factors(v_hit, v_miss, k_phi):
    """``exp(-+k_phi v)`` for both looks: the factor on ``phi`` of a look on the positive
    (``f_pos_*``) or negative (``f_neg_*``) side of ``Q = 0`` (eq. 6)."""
    return (math.exp(-k_phi * v_hit), math.exp(-k_phi * v_miss),
            math.exp(k_phi * v_hit), math.exp(k_phi * v_miss))


@inline
def _phi_after_look(phi_old, q_old, q_new, hit, v_abs, f, k_phi):
    """Eq. 6 after one look, ``exp(-k_phi |Q_new|)``. Where ``Q`` stays at least ``|v|`` from
    0 on one side, ``exp(-k|Q + v|) = exp(-k|Q|) exp(-+k v)``: one multiplication by a factor
    of ``f`` (:func:`_phi_factors`); near 0, where the sign may flip, ``exp``."""
    if q_new >= v_abs:
        if q_old > 0.0:
            return phi_old * (f[0] if hit else f[1])
        return math.exp(-k_phi * q_new)
    if q_new <= -v_abs:
        if q_old < 0.0:
            return phi_old * (f[2] if hit else f[3])
        return math.exp(k_phi * q_new)
    return math.exp(-k_phi * abs(q_new))


@kernel
def sense_shared(step, keys, pos, team_of_agent, rects, dx, dy, r2, target_id, p, q,
                 inc_hit, inc_miss, scale, k_phi, log_odds, phi, team_phi_sum, first_sight, looks):
    """Sense, fuse and update the uncertainty for teams that share one map (fast path).

    With every member of a team in communication range, consensus (eq. 5) leaves all maps of the
    team equal and ``Q_team += (1/N_t) sum_j v_j``; ``sum`` fusion gives ``Q_team += sum_j v_j``.
    Teams own disjoint sub-areas and observe only their own, so one ``(ny, nx)`` map per copy
    holds every team's map on its own sub-area. ``phi`` (eq. 6) is updated after every look:
    the deltas of a cell seen by several agents in one step telescope to its final value.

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
    nx = log_odds.shape[2]
    cells_y, cells_x = _footprint_buffers(r2, dx, dy)
    for b in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            t = team_of_agent[i]
            v_hit = scale[t] * inc_hit
            v_miss = scale[t] * inc_miss
            v_abs = max(abs(v_hit), abs(v_miss))
            f = _phi_factors(v_hit, v_miss, k_phi)
            h = agent_stream(keys[b], step, i)
            n = footprint(pos[b, i, 0], pos[b, i, 1], rects[t, 0], rects[t, 1], rects[t, 2],
                          rects[t, 3], dx, dy, r2, cells_y, cells_x)
            acc = 0.0
            for c in range(n):
                iy, ix = cells_y[c], cells_x[c]
                tid = target_id[b, iy, ix]
                hit = observe(h, iy * nx + ix, tid, p, q)
                if hit and tid >= 0 and first_sight[b, tid] < 0:
                    first_sight[b, tid] = step
                q_old = log_odds[b, iy, ix]
                q_new = q_old + (v_hit if hit else v_miss)
                log_odds[b, iy, ix] = q_new
                phi_old = phi[b, iy, ix]
                phi_new = _phi_after_look(phi_old, q_old, q_new, hit, v_abs, f, k_phi)
                acc += phi_new - phi_old
                phi[b, iy, ix] = phi_new
            looks[b, i] = n
            team_phi_sum[b, t] += acc


@kernel
def sense_per_agent(step, keys, pos, team_of_agent, rects, dx, dy, r2, target_id, p, q,
                    inc_hit, inc_miss, increments, first_sight, looks):
    """Draw every agent's looks and add its increments ``v_i`` (eq. 4) into ``increments``.

    The general path (finite communication range, or no fusion): fusion is done afterwards on
    whole maps. ``increments`` is ``(B, N, ny, nx)`` and must be zero on entry. The looks and
    random draws are those of :func:`sense_shared`; other arguments as there.
    """
    nx = increments.shape[3]
    cells_y, cells_x = _footprint_buffers(r2, dx, dy)
    for b in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            t = team_of_agent[i]
            h = agent_stream(keys[b], step, i)
            n = footprint(pos[b, i, 0], pos[b, i, 1], rects[t, 0], rects[t, 1], rects[t, 2],
                          rects[t, 3], dx, dy, r2, cells_y, cells_x)
            for c in range(n):
                iy, ix = cells_y[c], cells_x[c]
                tid = target_id[b, iy, ix]
                hit = observe(h, iy * nx + ix, tid, p, q)
                if hit and tid >= 0 and first_sight[b, tid] < 0:
                    first_sight[b, tid] = step
                increments[b, i, iy, ix] += inc_hit if hit else inc_miss
            looks[b, i] = n


@kernel
def look_credit(step, keys, pos, team_of_agent, rects, dx, dy, r2, target_id, p, q,
                inc_hit, inc_miss, weight, k_phi, team_log_odds, credit):
    """Each agent's difference credit of step ``step``: its team's summed uncertainty had its
    own looks of this step been absent, minus the actual one (eq. 6 on the fused team map).

    The fused team map is linear in each look (eq. 5): without agent ``i``'s looks the team map
    is ``Q_team - a_i v_i`` on ``i``'s footprint and unchanged elsewhere, with ``a_i`` the weight
    of ``i``'s increment in the team map (``weight``, from :meth:`Simulation.difference_credit`).
    So ``D_i = sum_{c in F_i} exp(-k_phi |Q_c - a_i v_i,c|) - exp(-k_phi |Q_c|)``, exactly,
    including cells that teammates saw too (their looks stay in ``Q_c``). The looks are redrawn
    from the counter-based generator: the same cells and ``Z`` as the step's sensing kernel.

    Args:
        weight: ``(B, N)`` ``a_i``.
        team_log_odds: ``(B, ny, nx)`` each team's fused map after the step.
        credit: ``(B, N)`` output ``D_i`` (summed uncertainty, not yet divided by ``Phi_O(0)``).
        Others as in :func:`sense_shared`; ``pos`` the positions the step sensed from.
    """
    nx = team_log_odds.shape[2]
    cells_y, cells_x = _footprint_buffers(r2, dx, dy)
    for b in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            t = team_of_agent[i]
            a = weight[b, i]
            h = agent_stream(keys[b], step, i)
            n = footprint(pos[b, i, 0], pos[b, i, 1], rects[t, 0], rects[t, 1], rects[t, 2],
                          rects[t, 3], dx, dy, r2, cells_y, cells_x)
            acc = 0.0
            for c in range(n):
                iy, ix = cells_y[c], cells_x[c]
                hit = observe(h, iy * nx + ix, target_id[b, iy, ix], p, q)
                q_all = team_log_odds[b, iy, ix]
                q_without = q_all - a * (inc_hit if hit else inc_miss)
                acc += math.exp(-k_phi * abs(q_without)) - math.exp(-k_phi * abs(q_all))
            credit[b, i] = acc
