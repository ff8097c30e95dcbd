"""The search-and-coverage task on top of the core: per-agent rewards (docs/model.md §10).

Shared by the PettingZoo env and the batched RL adapter, so both give the same rewards.

Terms, each weighted from :class:`~csc_env.config.schema.RewardConfig` and reported by name:

* ``uncertainty``: the drop of the agent's team's summed uncertainty over its sub-area this step,
  divided by the region's initial summed uncertainty ``Phi_O(0)``. With team credit
  (``team_credit = 1``, the default) every agent of the team gets it, so one agent's return over
  a mission equals its team's ``q_Si`` and the teams' returns add up to ``f2``. With
  ``team_credit = c < 1`` an agent gets ``c * team + (1 - c) * own`` where ``own`` is the team's
  drop times the agent's share of the team's looks this step (the shares add up to the team's).
  With ``credit: difference`` an agent gets its difference reward instead: the team's drop
  minus the drop had the agent's own looks of this step been absent
  (:meth:`~csc_env.core.Simulation.difference_credit`, over ``Phi_O(0)``); returns then no
  longer add up to ``q_Si`` or ``f2``.
* ``detection``: per target newly sighted (first ``Z = 1``) by the agent's team this step.
* ``outside``: ``-1`` per step the agent spends outside its own sub-area.
"""

from __future__ import annotations

import numpy as np

from csc_env.config import RewardConfig
from csc_env.core.simulation import Simulation

__all__ = ["SearchTask", "REWARD_TERMS"]

REWARD_TERMS = ("uncertainty", "detection", "outside")


class SearchTask:
    """Rewards of every agent of every copy of a :class:`Simulation`."""

    def __init__(self, sim: Simulation, reward_cfg: RewardConfig):
        self.sim = sim
        self.cfg = reward_cfg
        self.weights = {"uncertainty": reward_cfg.w_uncertainty,
                        "detection": reward_cfg.w_detection,
                        "outside": reward_cfg.w_outside}

    def reset(self) -> None:
        """Call after ``sim.reset()``."""
        sim = self.sim
        self._prev_sum = sim.team_phi_sum.copy()
        self._prev_seen = sim.first_sight >= 0
        # team of each target of each copy (the team whose domain holds its cell)
        tg = sim.targets
        valid = tg[..., 0] >= 0
        self._target_team = np.where(valid, sim.cell_team[np.maximum(tg[..., 0], 0),
                                                           np.maximum(tg[..., 1], 0)], -1)

    def rewards(self) -> tuple[np.ndarray, dict]:
        """Rewards of the step just taken.

        Returns:
            ``(total (B, N), terms)`` with ``terms[name] (B, N)`` the unweighted terms.
        """
        sim = self.sim
        team = sim.layout.team_of_agent
        B, T = sim.batch, sim.n_teams
        cur = sim.team_phi_sum
        drop = (self._prev_sum - cur) / sim.region_phi_sum0[:, None]  # (B, T)
        self._prev_sum = cur.copy()  # the core updates team_phi_sum in place
        unc = drop[:, team]
        c = self.cfg.team_credit
        if self.cfg.credit == "difference":
            unc = sim.difference_credit() / sim.region_phi_sum0[:, None]
        elif c < 1.0:
            looks = sim.looks.astype(np.float64)
            team_looks = np.zeros((B, T))
            for t in range(T):
                team_looks[:, t] = looks[:, team == t].sum(axis=1)
            tl = team_looks[:, team]
            share = np.divide(looks, tl, out=np.zeros_like(looks), where=tl > 0)
            unc = c * unc + (1.0 - c) * unc * share
        seen = sim.first_sight >= 0
        new = seen & ~self._prev_seen
        self._prev_seen = seen
        if new.any():
            # team t of copy b -> bin b * T + t (padded targets are never seen)
            bins = (self._target_team + T * np.arange(B)[:, None])[new]
            new_per_team = np.bincount(bins, minlength=B * T).reshape(B, T).astype(np.float64)
            det = new_per_team[:, team]
        else:
            det = np.zeros((B, sim.n_agents))
        out = sim.inside_own_area().astype(np.float64) - 1.0
        terms = {"uncertainty": unc, "detection": det, "outside": out}
        w = self.weights
        total = w["uncertainty"] * unc + w["detection"] * det + w["outside"] * out
        return total, terms
