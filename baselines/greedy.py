"""Greedy expected-information-gain planner: a strong scripted reference.

Each step every UAV picks, among ``n_turns`` evenly spaced constant turn rates in
``[-psi_dot_max, psi_dot_max]``, the one whose ``horizon``-step path (the unicycle of sec. 2 with
the wall reflection of the config) is expected to remove the most uncertainty from its team's map,
and flies the first step of it (receding horizon). It uses only what a UAV could know: its own
fused map, its team's positions and headings, its own state and the config; never the targets.

Expected uncertainty of a cell after ``n`` looks. The UAV's map says the cell holds a target with
``P = 1 / (1 + exp(Q))`` (eq. 3). A look is positive with probability ``p`` on a target and ``q``
elsewhere (eq. 1), so ``k`` positives of ``n`` have probability
``P Binom(k; n, p) + (1 - P) Binom(k; n, q)``, after which the map reads
``Q' = Q + s (k ln(q/p) + (n - k) ln((1-q)/(1-p)))`` (eqs. 4-5). ``s`` is the fusion's factor on
one look as the team's map sees it: ``1/N_t`` for consensus (eq. 5 with every member in range:
``Q_team += (1/N_t) sum_j v_j``; with a finite range the team's mean map also moves by
``v / N_t`` per look), ``1`` for ``sum`` and ``none`` (the looking UAV's own map takes ``v``).
The expected uncertainty is ``E[phi] = sum_k (...) exp(-k_phi |Q'|)`` (eq. 6): the planner
scores a path by ``sum_c E[phi_c | n_prev] - E[phi_c | n_prev + n_own]`` over the cells of its
team's domain (looks elsewhere are not recorded, sec. 5).

Teammates are planned in turn: within a team, agents in index order, each counting the looks of
the paths its lower-index teammates just chose (``n_prev``), so a team spreads out instead of
flying the same best path. A UAV can do this itself: its teammates' states and (in the
shared-map setting) their map are what it knows. With per-agent maps (finite range, fusion
``none``) each agent scores on its own map, its teammates' planned looks counted as if fused.

Ties (equal scores) go to the straighter turn rate (candidates are tried in the order
``0, -du, +du, -2du, ...``). An agent none of whose candidate paths reaches its team's domain
(every score exactly 0) turns toward its Voronoi centroid like the gradient controller (eqs. 7-10).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from csc_baselines import _greedy_kernels as kern
from csc_baselines.gradient import exact_turn_rate
from csc_env.policy import Policy, SimView

__all__ = ["GreedyPolicy", "candidate_turn_rates", "candidate_plans", "look_scale", "PATH_SHAPES"]

#: Candidate path families: ``constant`` (each turn rate held over the look-ahead) and
#: ``turn-straight`` (those, plus each non-zero rate held for 1 .. horizon - 1 steps, then
#: straight).
PATH_SHAPES = ("constant", "turn-straight")


def candidate_turn_rates(n_turns: int, turn_rate_max: float) -> np.ndarray:
    """``n_turns`` evenly spaced turn rates in ``[-u_max, u_max]``, straightest first.

    Order ``0, -du, +du, -2du, +2du, ...`` (``n_turns`` odd), the order ties are broken in.
    """
    if int(n_turns) != n_turns or n_turns < 1 or n_turns % 2 == 0:
        raise ValueError(f"greedy: n_turns must be an odd integer >= 1, got {n_turns}")
    grid = np.linspace(-turn_rate_max, turn_rate_max, int(n_turns)) if n_turns > 1 \
        else np.zeros(1)
    order = np.argsort(np.abs(np.arange(n_turns) - n_turns // 2) * 2
                       - (np.arange(n_turns) < n_turns // 2), kind="stable")
    return grid[order]


def candidate_plans(n_turns: int, horizon: int, turn_rate_max: float,
                    shape: str = "constant") -> np.ndarray:
    """``(U, horizon)`` candidate turn-rate sequences, in the order ties are broken in.

    ``constant``: the ``n_turns`` rates of :func:`candidate_turn_rates`, each held;
    ``turn-straight`` adds, for ``m = 1 .. horizon - 1`` and each non-zero rate, ``m`` steps of
    it then straight.
    """
    if shape not in PATH_SHAPES:
        raise ValueError(f"greedy: paths must be one of {', '.join(PATH_SHAPES)}, got {shape!r}")
    rates = candidate_turn_rates(n_turns, turn_rate_max)
    plans = [np.full(horizon, u) for u in rates]
    if shape == "turn-straight":
        for m in range(1, horizon):
            for u in rates[rates != 0.0]:
                plan = np.zeros(horizon)
                plan[:m] = u
                plans.append(plan)
    return np.array(plans).reshape(len(plans), horizon)


def look_scale(sim: SimView) -> np.ndarray:
    """``(T,)`` the factor on one look's increment as the team's map sees it (see module doc):
    the core's own (``Simulation.look_scale``), as a writable float64 copy."""
    return np.array(sim.look_scale, dtype=np.float64)


class GreedyPolicy(Policy):
    """Myopic expected-information-gain planner (module docstring).

    Args:
        horizon: look-ahead steps of each candidate path (>= 1; truncated at ``t_f``).
        n_turns: number of constant turn rates tried (odd, >= 1).
        fallback: ``"centroid"`` (turn toward the Voronoi centroid when no candidate reaches the
            team's domain) or ``"straight"`` (fly straight then).
        paths: candidate path family, one of :data:`PATH_SHAPES`.

    Attributes after :meth:`act`: ``last_gains (B, N, U)`` each candidate's score, in the
    order of :meth:`plans`.
    """

    name = "greedy"
    uses_observations = False

    def __init__(self, horizon: int = 6, n_turns: int = 5, fallback: str = "centroid",
                 paths: str = "constant"):
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"greedy: horizon must be an integer >= 1, got {horizon}")
        candidate_plans(n_turns, 1, 1.0, paths)  # validates n_turns and paths
        if fallback not in ("centroid", "straight"):
            raise ValueError(f"greedy: fallback must be 'centroid' or 'straight', got {fallback!r}")
        self.horizon = int(horizon)
        self.n_turns = int(n_turns)
        self.fallback = fallback
        self.paths = paths
        self.last_gains: Optional[np.ndarray] = None

    @classmethod
    def from_config(cls, cfg) -> "GreedyPolicy":
        """The settings of ``cfg.controller`` (``greedy_horizon``, ``greedy_turns``,
        ``greedy_paths``, ``greedy_fallback``)."""
        c = cfg.controller
        return cls(c.greedy_horizon, c.greedy_turns, c.greedy_fallback, c.greedy_paths)

    def plans(self, sim: SimView) -> np.ndarray:
        """``(U, h)`` the candidate plans of this step (``h``: the horizon, cut at ``t_f``)."""
        horizon = max(1, min(self.horizon, sim.n_steps - sim.k))
        return candidate_plans(self.n_turns, self.horizon, sim.cfg.uav.turn_rate_max_rad_s,
                               self.paths)[:, :horizon]

    def act(self, sim: SimView, obs: Optional[np.ndarray] = None) -> np.ndarray:
        cand = np.ascontiguousarray(self.plans(sim))
        horizon = cand.shape[1]
        B, N = sim.batch, sim.n_agents
        u = np.empty((B, N))
        gains = np.empty((B, N, len(cand)))
        lay, g = sim.layout, sim.grid
        kern.greedy_turn_rates(
            sim.pos, sim.heading, sim.log_odds, sim.map_of_agent, sim.team_members,
            lay.team_sizes.astype(np.int64), lay.rects.astype(np.int64), g.dx, g.dy,
            sim.footprint_radius ** 2, sim.speed, sim.dt, g.width, g.height,
            sim.cfg.uav.boundary == "reflect", cand, horizon, sim.p, sim.q,
            sim.inc_hit, sim.inc_miss, look_scale(sim), sim.k_phi, u, gains)
        self.last_gains = gains
        lost = (gains == 0.0).all(axis=-1)
        if lost.any():
            if self.fallback == "straight":
                u[lost] = 0.0
            else:
                _, centroid = sim.voronoi_moments()
                turn = exact_turn_rate(sim.pos, sim.heading, centroid, sim.dt,
                                       sim.cfg.uav.turn_rate_max_rad_s)
                u[lost] = turn[lost]
        return u
