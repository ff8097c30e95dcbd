"""Plain (numpy + Python) twin of the team planner in ``baselines/_planner_kernels.py``.

Written from the model in ``baselines/planner.py``'s docstring, not from the kernel: a plan's
score is recomputed from scratch for every move (whole-grid footprint masks from
``reference_greedy.look_counts``, paths from the numpy kinematics, expectations from
``math.comb``), where the kernel only re-scores the cells a move changes.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from csc_baselines._planner_kernels import REL_TOL
from csc_env.policy import Policy
from csc_baselines.greedy import candidate_plans, candidate_turn_rates, look_scale

from reference_greedy import expected_uncertainty_cells, look_counts, path_of


def team_counts(sim, team: int, states, plans) -> np.ndarray:
    """``(ny, nx)`` looks of every member's plan (``states``: ``(x, y, psi)`` per member)."""
    counts = np.zeros((sim.grid.ny, sim.grid.nx), dtype=np.int64)
    for (x, y, psi), plan in zip(states, plans):
        counts += look_counts(sim, path_of(sim, x, y, psi, plan), team)
    return counts


def target_posterior(sim, b: int, qmap: np.ndarray, scale: float) -> np.ndarray:
    """``(ny, nx)`` ``planner_belief: targets``: each cell's chance of a target given the team's
    looks, by Bayes' rule on odds. Before any look the world's draw gives the cell the chance
    ``rho = n_targets w / sum w`` (``w = P0 - p_floor``: the mixture); the team's looks moved its
    map from ``Q0`` to ``qmap`` by ``scale`` times their log-likelihood ratios of "no target",
    so the odds of "no target" are ``(1 - rho)/rho`` times ``exp((qmap - Q0)/scale)``."""
    pc = sim.cfg.prior
    q0 = np.asarray(sim.log_odds0[b], float)
    w = 1.0 / (1.0 + np.exp(q0)) - pc.p_floor
    rho = pc.n_targets * w / w.sum()
    odds_none = (1.0 - rho) / rho * np.exp((qmap - q0) / scale)
    return 1.0 / (1.0 + odds_none)


def score_of(sim, qmap: np.ndarray, counts: np.ndarray, scale: float, base=None,
             prob=None) -> float:
    """``sum_c E[phi_c | base_c] - E[phi_c | base_c + counts_c]`` (``base`` default 0; looks'
    outcomes weighed by ``prob (ny, nx)``, default the map's own ``P``)."""
    base = np.zeros_like(counts) if base is None else base
    cells = counts > 0
    pc = None if prob is None else prob[cells]
    e0 = expected_uncertainty_cells(qmap[cells], base[cells], scale, sim.p, sim.q, sim.k_phi, pc)
    e1 = expected_uncertainty_cells(qmap[cells], base[cells] + counts[cells], scale, sim.p,
                                    sim.q, sim.k_phi, pc)
    return float((e0 - e1).sum())


def improve_reference(sim, team: int, states, plans: np.ndarray, qmap: np.ndarray,
                      levels, blocks, sweeps: int, prob=None) -> float:
    """Local search on ``plans (Nt, H)`` (in place); returns the final score."""
    scale = float(look_scale(sim)[team])

    def score(p):
        return score_of(sim, qmap, team_counts(sim, team, states, p), scale, prob=prob)

    current = score(plans)
    H = plans.shape[1]
    for _ in range(sweeps):
        for size in blocks:
            for m in range(len(states)):
                for a in range(0, H, size):
                    b = min(H, a + size)
                    best_gain, best_u = 0.0, None
                    for u in levels:
                        if np.all(plans[m, a:b] == u):
                            continue
                        trial = plans.copy()
                        trial[m, a:b] = u
                        gain = score(trial) - current
                        if gain > best_gain + REL_TOL * abs(current):
                            best_gain, best_u = gain, u
                    if best_u is not None:
                        plans[m, a:b] = best_u
                        current = score(plans)
    return current


def rollout_reference(sim, team: int, states, horizon: int, qmap: np.ndarray, cands,
                      look: int, prob=None) -> np.ndarray:
    """Greedy flown forward on the expected map: ``(Nt, horizon)`` first plans."""
    scale = float(look_scale(sim)[team])
    states = [tuple(s) for s in states]
    committed = np.zeros((sim.grid.ny, sim.grid.nx), dtype=np.int64)
    plans = np.zeros((len(states), horizon))
    for s in range(horizon):
        h = min(look, horizon - s)
        windows = np.zeros_like(committed)
        for m, (x, y, psi) in enumerate(states):
            best, best_c, best_own = -1.0, 0, None
            for c, plan in enumerate(cands[:, :h]):
                own = look_counts(sim, path_of(sim, x, y, psi, plan), team)
                g = score_of(sim, qmap, own, scale, base=committed + windows, prob=prob)
                if c == 0 or g > best + REL_TOL * abs(best):
                    best, best_c, best_own = g, c, own
            plans[m, s] = cands[best_c, 0]
            windows += best_own
        for m, (x, y, psi) in enumerate(states):
            (x1, y1), = path_of(sim, x, y, psi, [plans[m, s]])
            # the heading after the step, as the kinematics leave it
            states[m] = (x1, y1, _heading_after(sim, x, y, psi, plans[m, s]))
            committed += look_counts(sim, [(x1, y1)], team)
    return plans


def _heading_after(sim, x, y, psi, u):
    from csc_env.core.models import unicycle_step

    _, heading, _ = unicycle_step(np.array([x, y]), np.array(psi), sim.speed, np.array(u),
                                  sim.dt, sim.cfg.uav.turn_rate_max_rad_s, sim.grid.width,
                                  sim.grid.height, sim.cfg.uav.boundary)
    return float(heading)


class ReferencePlannerPolicy(Policy):
    """The twin as a policy (same defaults and schedule as
    :class:`csc_baselines.planner.PlannerPolicy`)."""

    name = "planner-reference"

    def __init__(self, n_turns=5, blocks=(8, 4, 2), sweeps=1, first_sweeps=4, init_look=6,
                 horizon=0, sweep_every=1, belief="map"):
        self.n_turns, self.blocks, self.sweeps = n_turns, tuple(blocks), sweeps
        self.belief = belief
        self.first_sweeps, self.init_look = first_sweeps, init_look
        self.horizon, self.sweep_every = horizon, sweep_every
        self.plans: Optional[np.ndarray] = None

    def reset(self, sim, seed=None):
        self.plans = np.zeros((sim.batch, sim.n_agents, sim.n_steps))

    def act(self, sim, obs=None):
        k = sim.k
        # the plan covers the next `horizon` steps (0: to t_f)
        horizon = sim.n_steps - k if self.horizon == 0 else min(self.horizon, sim.n_steps - k)
        u_max = sim.cfg.uav.turn_rate_max_rad_s
        levels = np.sort(candidate_turn_rates(self.n_turns, u_max))
        cands = candidate_plans(self.n_turns, max(1, self.init_look), u_max)
        out = np.zeros((sim.batch, sim.n_agents))
        for b in range(sim.batch):
            for t in range(len(sim.layout.rects)):
                idx = np.flatnonzero(sim.layout.team_of_agent == t)
                states = [(*sim.pos[b, j], sim.heading[b, j]) for j in idx]
                qmap = sim.log_odds[b, sim.map_of_agent[idx[0]]]
                prob = (None if self.belief == "map"
                        else target_posterior(sim, b, qmap, float(look_scale(sim)[t])))
                plans = self.plans[b, idx, k:k + horizon].copy()
                if k == 0 and self.init_look > 0:
                    plans = rollout_reference(sim, t, states, horizon, qmap, cands,
                                              self.init_look, prob)
                if k % self.sweep_every == 0:
                    improve_reference(sim, t, states, plans, qmap, levels, self.blocks,
                                      self.first_sweeps if k == 0 else self.sweeps, prob)
                self.plans[b, idx, k:k + horizon] = plans
                out[b, idx] = plans[:, 0]
        return out
