"""Team planner: receding-horizon local search over each team's plans.

Where ``greedy`` looks a few steps ahead, each team here keeps a plan for every member (one turn
rate per step, over the next ``horizon`` steps or to ``t_f``) and improves it by local search
(every ``sweep_every`` steps; the plan is flown between) on the same
objective greedy scores a path with: the expected uncertainty the team's looks remove from its
map over its own domain, ``sum_c E[phi_c | 0] - E[phi_c | n_c]`` with ``n_c`` the looks of all
members' planned paths on cell ``c`` and the exact binomial expectation of
:func:`csc_baselines._greedy_kernels.expected_uncertainty` (one look moves the team's map by
``1/N_t`` of a full update under consensus). Members fly the first step of their plans; the
rest is the next step's starting point, so the plan follows the map as looks come in (the
expectation is re-taken on the map as it is). With a bounded ``horizon`` the step entering the
plan's window is straight until the search turns it.

The move of the search: set ``b`` consecutive steps of one member's plan to one of ``n_turns``
evenly spaced turn rates (``b`` from ``blocks``, largest first, blocks aligned at the current
step); each member and block takes its best level if it raises the team's score. At the first
step the plan is greedy flown forward on the expected map (``init_look``-step candidates; the
team's own planned looks count as made), then ``first_sweeps`` passes; ``sweeps`` every step
after.

It is centralised per team: a team's members plan together on the team's map (the consensus
map every member holds when all are in range; with per-agent maps, the lowest-index member's).
It never sees the targets. A scripted reference, and the teacher of the learned small policy.

Seeded by a policy (``seed_policy``, the spec ``planner-seeded:SPEC``): the first plan is that policy
flown forward to ``t_f`` instead of greedy, on an :func:`imagined_copy` of the mission (what a
policy may know: positions, headings, fused maps, the prior and the step; no targets, sensor
noise of its own); every ``reseed`` steps after, the policy is flown forward again from the
state reached, and each team keeps whichever scores higher: its carried plan after ``sweeps``
passes (a reseed step always searches), or the new rollout after ``first_sweeps`` passes. Search seeded by a learned policy, and
a learned policy cloned from that search, is expert iteration (Anthony et al. 2017, "Thinking
Fast and Slow with Deep Learning and Tree Search"): ``csc_train.bc.imitation`` with the teacher
``planner-seeded:student``.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from csc_baselines import _planner_kernels as kern
from csc_baselines.greedy import candidate_plans, candidate_turn_rates, look_scale
from csc_env.core import Simulation, World, sensor_key
from csc_env.envs.observation import observation_builder_for
from csc_env.policy import Policy, SimView

__all__ = ["PlannerPolicy", "imagined_copy", "policy_rollout", "belief_calibration", "target_density",
           "BELIEFS"]

#: What weighs a look's outcomes in the planner's expectation (``controller.planner_belief``)
BELIEFS = ("map", "targets")


def target_density(sim: SimView, b: int) -> np.ndarray:
    """``(ny, nx)`` the probability that each cell of copy ``b`` holds one of the world's
    ``prior.n_targets`` targets before any look, as the world draws them: proportional to the
    mixture ``g`` (``P0 - p_floor``, docs/model.md §2), or to a user prior (``prior.prior_path``),
    summing to ``n_targets`` (clipped into ``(0, 1)``). With user targets (``prior.targets_path``)
    their number is taken to be ``prior.n_targets`` all the same."""
    pc = sim.cfg.prior
    p0 = 1.0 / (1.0 + np.exp(np.asarray(sim.log_odds0[b], float)))  # eq. 3
    w = p0 if pc.prior_path is not None else np.clip(p0 - pc.p_floor, 0.0, None)
    total = float(w.sum())
    rho = (pc.n_targets * w / total) if total > 0 else np.zeros_like(w)
    return np.clip(rho, 1e-12, 1.0 - 1e-12)


def belief_calibration(sim: SimView, b: int, scale: float, belief: str = "map") -> tuple:
    """``(a (ny, nx), b)`` of :func:`csc_baselines._planner_kernels.outcome_probability` for a team
    whose looks move its map by ``scale`` times a full update.

    ``map``: ``(0, 1)``, the map's own ``P``. ``targets``: the posterior of the world's target
    draw (:func:`target_density`, ``rho``) given the team's looks. The looks' increments are the
    sensor's log-likelihood ratios (eq. 4) and the team's map holds ``Q = Q0 + scale * sum v``
    (consensus with every member in range: ``scale = 1/N``), so the posterior log-odds of "no
    target" are ``ln((1 - rho)/rho) + (Q - Q0)/scale``: ``a = ln((1 - rho)/rho) - Q0/scale``,
    ``b = 1/scale``. The map's ``P`` starts at the prior (0.3 to 0.8 by default) while a world
    of 80 targets on 40 000 cells has ``rho`` near 0.002, so the map expects far more positive
    looks than the world gives.
    """
    q0 = np.asarray(sim.log_odds0[b], float)
    if belief == "map":
        return np.zeros_like(q0), 1.0
    if belief != "targets":
        raise ValueError(f"planner: belief must be one of {', '.join(BELIEFS)}, got {belief!r}")
    rho = target_density(sim, b)
    return np.ascontiguousarray(np.log((1.0 - rho) / rho) - q0 / scale), 1.0 / scale


def imagined_copy(sim: SimView) -> Simulation:
    """A copy of ``sim``'s mission at its step that holds only what a policy may know: the
    positions, headings, fused maps, prior and step. It has no targets, and senses with keys
    of its own (from the copies' sensor seeds and the step, never the mission's keys), so a
    flight on it is a guess of the mission's future, not a look at it. Its ``world_seeds`` and
    ``sensor_seeds`` are the mission's, so a policy keying its own randomness by them (``random``)
    keys it per copy as it does in the mission."""
    B, k, lay = sim.batch, sim.k, sim.layout
    img = Simulation(sim.cfg, batch=B, design=lay.design, segregated=lay.segregated,
                     record=False)
    prior = 1.0 / (1.0 + np.exp(np.asarray(sim.log_odds0)))  # eq. 3
    none = np.zeros((0, 2), dtype=np.int64)
    img.reset(worlds=[World(grid=img.grid, prior=prior[b], targets=none) for b in range(B)],
              sensor_seeds=[0] * B)
    img.log_odds0, img.phi0 = np.array(sim.log_odds0), np.array(sim.phi0)
    img.log_odds, img.phi = np.array(sim.log_odds), np.array(sim.phi)
    img.pos, img.heading = np.array(sim.pos), np.array(sim.heading)
    img.k = k
    img.world_seeds, img.sensor_seeds = list(sim.world_seeds), list(sim.sensor_seeds)
    img.keys = np.array([sensor_key(977 * int(s) + 31 * k + 12345) for s in sim.sensor_seeds],
                        dtype=np.uint64)
    return img


def policy_rollout(policy: Policy, sim: SimView, seed: Optional[int] = None) -> np.ndarray:
    """``policy``'s turn rates ``(B, N, T - k)`` flown from ``sim``'s state to ``t_f`` on its
    :func:`imagined_copy` (with the observations ``policy.observation_settings`` asks for; the
    policy is reset with ``seed``, the policy seed)."""
    img = imagined_copy(sim)
    view = SimView(img)
    builder = (observation_builder_for(img, policy.observation_settings(sim.cfg))
               if policy.uses_observations else None)
    policy.reset(view, seed)
    out = np.zeros((sim.batch, sim.n_agents, sim.n_steps - sim.k))
    while not img.done:
        u = policy.act(view, None if builder is None else builder.build())
        out[:, :, img.k - sim.k] = u
        img.step(u)
    return out


class PlannerPolicy(Policy):
    """Receding-horizon team planner (module docstring).

    Args:
        n_turns: turn-rate levels of a move (odd, >= 3), evenly spaced in
            ``[-psi_dot_max, psi_dot_max]``.
        blocks: block lengths (steps) of the moves, tried in this order each sweep.
        sweeps: passes of the local search per step after the first.
        first_sweeps: passes at the mission's first step.
        init_look: look-ahead (steps) of the greedy flown forward on the expected map that gives
            the first plan (0: the first plan is straight).
        horizon: steps planned and scored ahead (0: to ``t_f``).
        sweep_every: the local search runs every this many steps (at the first step always).
        replan: drop the plan at every step and plan afresh, as at the first step (greedy
            flown forward, then ``first_sweeps`` passes): a planner without memory, whose action
            depends on the present state alone (``benchmarks/probe_bc_inputs.py --teacher
            replan``); not a config field.
        seed_policy: a policy whose forward flight on an :func:`imagined_copy` replaces the
            forward greedy as the first plan (module docstring; ``None``: greedy).
        reseed: with ``seed_policy``, fly it forward again every this many steps and keep, per
            team, the better of the carried and the new plan (0: at the first step only).
        belief: what weighs a look's outcomes in the expectation (:func:`belief_calibration`):
            ``map`` (the map's own ``P``, as greedy) or ``targets`` (the world's target draw
            updated by the team's looks).

    Attributes after :meth:`act`: ``last_scores (B, T)`` each team's planned score (NaN on a
    step without a search); ``reseeds_won`` / ``reseeds_lost``: reseeds (per copy and team)
    where the new rollout's plan was kept / the carried one. With ``record_values = True`` (not
    a config field; ``benchmarks/probe_value_fit.py``), also ``last_values (B, N, n_turns)``:
    per UAV and turn-rate level (ascending), what setting the first ``blocks[-1]`` steps of its
    plan to that level would change its team's score by, every other plan kept
    (:func:`~csc_baselines._planner_kernels.team_move_values`, at the plans just chosen, on
    every step): the values behind the action, 0 at a level the whole block already holds.
    """

    name = "planner"
    uses_observations = False

    def __init__(self, n_turns: int = 5, blocks: Sequence[int] = (8, 4, 2), sweeps: int = 1,
                 first_sweeps: int = 4, init_look: int = 6, horizon: int = 0,
                 sweep_every: int = 1, replan: bool = False,
                 seed_policy: Optional[Policy] = None, reseed: int = 0, belief: str = "map"):
        if int(n_turns) != n_turns or n_turns < 3 or n_turns % 2 == 0:
            raise ValueError(f"planner: n_turns must be an odd integer >= 3, got {n_turns}")
        blocks = tuple(int(b) for b in blocks)
        if not blocks or min(blocks) < 1:
            raise ValueError(f"planner: blocks must be integers >= 1, got {blocks}")
        for key, v in (("sweeps", sweeps), ("first_sweeps", first_sweeps),
                       ("sweep_every", sweep_every)):
            if int(v) != v or v < 1:
                raise ValueError(f"planner: {key} must be an integer >= 1, got {v}")
        if int(init_look) != init_look or init_look < 0:
            raise ValueError(f"planner: init_look must be an integer >= 0, got {init_look}")
        if int(horizon) != horizon or horizon < 0:
            raise ValueError(f"planner: horizon must be an integer >= 0, got {horizon}")
        if int(reseed) != reseed or reseed < 0:
            raise ValueError(f"planner: reseed must be an integer >= 0, got {reseed}")
        if belief not in BELIEFS:
            raise ValueError(f"planner: belief must be one of {', '.join(BELIEFS)}, got {belief!r}")
        if seed_policy is not None and not isinstance(seed_policy, Policy):
            raise ValueError(f"planner: seed_policy must be a Policy, got {seed_policy!r}")
        self.n_turns = int(n_turns)
        self.blocks = np.array(blocks, dtype=np.int64)
        self.sweeps = int(sweeps)
        self.first_sweeps = int(first_sweeps)
        self.init_look = int(init_look)
        self.horizon = int(horizon)
        self.sweep_every = int(sweep_every)
        self.replan = bool(replan)
        self.seed_policy = seed_policy
        self.reseed = int(reseed)
        self.belief = belief
        if seed_policy is not None:
            self.name = f"planner-seeded:{seed_policy.name}"
        self._rollout: Optional[np.ndarray] = None
        self._seed: Optional[int] = None
        self.reseeds_won = self.reseeds_lost = 0
        self._plans: Optional[np.ndarray] = None
        self._tables: dict = {}
        self._calibration: dict = {}
        self.last_scores: Optional[np.ndarray] = None
        self.record_values = False
        self.last_values: Optional[np.ndarray] = None

    @classmethod
    def from_config(cls, cfg, seed_policy: Optional[Policy] = None) -> "PlannerPolicy":
        """The settings of ``cfg.controller`` (``planner_turns``, ``planner_blocks``,
        ``planner_sweeps``, ``planner_first_sweeps``, ``planner_init_look``,
        ``planner_horizon``, ``planner_sweep_every``, ``planner_belief``; ``planner_reseed`` with
        a ``seed_policy``)."""
        c = cfg.controller
        return cls(c.planner_turns, c.planner_blocks, c.planner_sweeps, c.planner_first_sweeps,
                   c.planner_init_look, c.planner_horizon, c.planner_sweep_every,
                   seed_policy=seed_policy, reseed=c.planner_reseed if seed_policy else 0,
                   belief=c.planner_belief)

    def reset(self, sim: SimView, seed: Optional[int] = None) -> None:
        self._seed = seed  # the policy seed, handed to the seed policy's rollouts
        self._plans = np.zeros((sim.batch, sim.n_agents, sim.n_steps))
        # per (copy, team's first member): the team's table of E[phi_c | n], kept from step to
        # step (kernel's improve_team_plans)
        self._tables = {}
        self._calibration = {}  # per (copy, team's first member): belief_calibration's (a, b)

    def act(self, sim: SimView, obs: Optional[np.ndarray] = None) -> np.ndarray:
        if self._plans is None or self._plans.shape != (sim.batch, sim.n_agents, sim.n_steps):
            self.reset(sim)
        k = sim.k
        u_max = sim.cfg.uav.turn_rate_max_rad_s
        g = sim.grid
        world = (g.dx, g.dy, sim.footprint_radius ** 2, sim.speed, sim.dt, g.width, g.height,
                 sim.cfg.uav.boundary == "reflect")
        levels = np.sort(candidate_turn_rates(self.n_turns, u_max))
        cands = np.ascontiguousarray(candidate_plans(self.n_turns, max(1, self.init_look), u_max))
        scale = look_scale(sim)
        members = sim.team_members
        self._rollout = None
        if self.seed_policy is not None and (k == 0 or self.replan
                                             or (self.reseed and k % self.reseed == 0)):
            self._rollout = policy_rollout(self.seed_policy, sim, self._seed)
        self.last_scores = np.zeros((sim.batch, len(sim.layout.rects)))
        if self.record_values:
            self.last_values = np.full((sim.batch, sim.n_agents, len(levels)), np.nan)
        out = np.zeros((sim.batch, sim.n_agents))
        for b in range(sim.batch):
            for t, rect in enumerate(sim.layout.rects.astype(np.int64)):
                idx = members[t][members[t] >= 0]
                sensor = (sim.p, sim.q, sim.inc_hit, sim.inc_miss, float(scale[t]), sim.k_phi)
                self.last_scores[b, t] = self._plan_team(sim, b, idx, rect, world, sensor,
                                                         levels, cands)
                out[b, idx] = self._plans[b, idx, k]
        return out

    def _plan_team(self, sim: SimView, b: int, idx: np.ndarray, rect: np.ndarray, world: tuple,
                   sensor: tuple, levels: np.ndarray, cands: np.ndarray) -> float:
        """Improve copy ``b``'s plans of the team of agents ``idx`` (in place); its score."""
        k = sim.k
        fresh = k == 0 or self.replan  # planned from nothing, as at the first step
        horizon = self.plan_steps(sim)
        plans = (np.zeros((len(idx), horizon)) if self.replan
                 else np.ascontiguousarray(self._plans[b, idx, k:k + horizon]))
        pos = np.ascontiguousarray(sim.pos[b, idx])
        heading = np.ascontiguousarray(sim.heading[b, idx])
        qmap = np.ascontiguousarray(sim.log_odds[b, sim.map_of_agent[idx[0]]])
        key = (b, int(idx[0]))
        if key not in self._calibration:  # the prior and the team's scale are the mission's
            self._calibration[key] = belief_calibration(sim, b, sensor[4], self.belief)
        cal = self._calibration[key]
        seeded = self._rollout is not None
        if seeded:  # the seed policy's plan for this team
            rolled = np.ascontiguousarray(self._rollout[b][idx][:, :horizon])
        if seeded and fresh:
            plans = rolled
        if key not in self._tables:
            self._tables[key] = kern.value_table(rect)
        table = self._tables[key]
        if fresh and not seeded and self.init_look > 0:
            kern.greedy_rollout(pos, heading, plans, horizon, qmap, rect, *world, cands,
                                self.init_look, *sensor, *table, *cal)
        if not (fresh or seeded) and k % self.sweep_every != 0:
            self._record_values(b, idx, pos, heading, plans, horizon, qmap, rect, world,
                                levels, sensor, table, cal)
            return np.nan  # no search this step: the plan is flown on
        score = kern.improve_team_plans(pos, heading, plans, horizon, qmap, rect, *world, levels,
                                        self.blocks, self.first_sweeps if fresh else self.sweeps,
                                        *sensor, *table, *cal)
        if seeded and not fresh:  # a reseed: the new rollout, searched as a first plan is
            s_new = kern.improve_team_plans(pos, heading, rolled, horizon, qmap, rect, *world,
                                            levels, self.blocks, self.first_sweeps, *sensor,
                                            *table, *cal)
            if s_new > score:
                plans, score = rolled, s_new
                self.reseeds_won += 1
            else:
                self.reseeds_lost += 1
        self._plans[b, idx, k:k + horizon] = plans
        self._record_values(b, idx, pos, heading, plans, horizon, qmap, rect, world, levels,
                            sensor, table, cal)
        return score

    def _record_values(self, b, idx, pos, heading, plans, horizon, qmap, rect, world, levels,
                       sensor, table, cal) -> None:
        """``last_values[b, idx]`` of the plans flown (with ``record_values``)."""
        if self.record_values:
            self.last_values[b, idx] = kern.team_move_values(
                pos, heading, np.ascontiguousarray(plans), horizon, qmap, rect, *world, levels,
                int(self.blocks[-1]), *sensor, *table, *cal)

    def planned_turn_rates(self, sim: SimView, steps: int) -> np.ndarray:
        """The plans after :meth:`act` at step ``k``: turn rates ``(B, N, steps)`` (rad/s) for
        steps ``k .. k + steps - 1`` (the first is the action just returned), NaN past ``t_f``
        (the labels of an action-chunking clone, ``csc_train.bc.imitation``)."""
        if self._plans is None:
            raise RuntimeError("planner: planned_turn_rates before act")
        k = sim.k
        out = np.full((sim.batch, sim.n_agents, int(steps)), np.nan)
        ahead = self._plans[:, :, k:k + int(steps)]
        out[:, :, :ahead.shape[2]] = ahead
        return out

    def plan_steps(self, sim: SimView) -> int:
        """Steps planned at this step: to ``t_f``, or ``horizon`` of them if that is sooner."""
        left = sim.n_steps - sim.k
        return left if self.horizon == 0 else min(self.horizon, left)
