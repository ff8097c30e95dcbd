"""``csc_v0``: multi-UAV cooperative search and coverage as a PettingZoo environment.

The environment of Ebrahimi, Roshanian and Bataleblu (JAST 2024): teams of fixed-wing UAVs fly
over a gridded region with a prior probability map of hidden static targets, look down with a
circular sensor that has false alarms and missed detections, fuse their log-odds maps inside
their team (consensus, eq. 5) and are rewarded for removing uncertainty from their team's
sub-area. It is a thin adapter (MPE2-style) over the one simulation core
:class:`csc_env.core.Simulation` (physics, sensing, fusion), the observation builder
:class:`csc_env.envs.observation.ObservationBuilder` and the task :class:`csc_env.envs.task.SearchTask`
(rewards); it computes nothing of the model itself.

Usage::

    import csc_env

    env = csc_env.parallel_env("configs/small.yaml", fusion__mode="sum")
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

    aec = csc_env.env("configs/small.yaml")          # the AEC version of the same env

Arguments (``parallel_env``, ``env`` and ``raw_env`` take the same ones):

* ``config``: a YAML path, a nested dict, a :class:`~csc_env.config.CSCConfig`, or ``None`` for
  the defaults (the paper's setting, equal to ``configs/paper.yaml``).
* ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"``.
* ``overrides``: dotted-path values on top of the config, e.g. ``{"fusion.mode": "sum"}``.
* ``max_cycles``: number of steps of an episode (sets ``mission.duration_s = max_cycles * dt``);
  default ``t_f / dt`` from the config.
* any other keyword is an override with ``__`` as the separator, gym-style:
  ``parallel_env(fusion__mode="none", env__obs_mode="dict")``.

Every value is validated when the env is built; a bad one raises
:class:`~csc_env.config.ConfigError` naming the field and its allowed range. So does a config
too big to build: its memory (maps, agents, observation arrays and spaces) is estimated first
(:mod:`csc_env.config.limits`), and one past the available memory, ``MAX_AGENTS`` UAVs or
``MAX_CELLS`` cells is refused naming the fields and the estimate, before anything is allocated.

Agents:
    ``uav_0 ... uav_{N-1}``, ``N = sum N_Si``, numbered team by team (team 0 = sub-area S1,
    bottom-left; 1 = S2 bottom-right; 2 = S3 top-left; 3 = S4 top-right). Without segregation
    (``mission.segregated: false``) there is a single team 0 over the whole region. No agent
    dies; every agent acts at every step. ``infos[agent]["team"]`` names its team.

Action space:
    ``Box(-1, 1, (1,), float32)``: the normalised turn rate, scaled to
    ``[-psi_dot_max, psi_dot_max]`` (``uav.turn_rate_max_rad_s``). Values beyond ``[-1, 1]`` are
    clipped, which is the turn-rate limit of eq. 10. With ``env.action_mode: discrete``:
    ``Discrete(n)`` (``env.n_discrete_actions``, odd) of evenly spaced turn rates from
    ``-psi_dot_max`` (action 0) to ``+psi_dot_max`` (action ``n - 1``); the middle one flies
    straight. A wrong shape, a NaN or infinite value, an unknown or a missing agent raise a
    ``ValueError`` naming the agent.

Observation space (agent ``i``'s own fused map only; see :mod:`csc_env.envs.observation`):
    * ``window`` ``(4, K, K)``, ``K = env.obs_window`` (21): the map around the UAV, rotated so
      the heading points up; channels uncertainty ``phi``, probability ``P``, inside-own-sub-area
      mask (0 outside the region), teammates; all in ``[0, 1]``.
    * ``coarse`` ``(1, G, G)``, ``G = env.obs_coarse`` (8): mean uncertainty over the team's
      sub-area, in ``[0, 1]``.
    * ``state`` ``(6,)``: ``x/W, y/H`` (in ``[0, 1]`` with ``uav.boundary: reflect``; widened by
      ``v t_f`` on each side with ``boundary: none``), ``cos psi, sin psi`` in ``[-1, 1]``,
      ``v / v_max`` (``v_max`` the upper design bound) and the remaining time fraction in
      ``[0, 1]``.
    * ``last_turn`` ``(1,)`` (only with ``env.obs_last_turn: true``): the UAV's own turn rate of
      the last step over ``psi_dot_max``, in ``[-1, 1]``.
    * ``teammates`` ``(n, 6)`` (only with ``env.obs_teammates: n > 0``): the ``n`` nearest
      teammates' ``present, forward, right, cos dpsi, sin dpsi, turn`` (offsets in half-window
      widths, bounded by the region's diagonal; zeros for an empty slot).
    * ``evidence`` ``(1, K, K)`` (only with ``env.obs_evidence: true``): the window's cells of
      the team's summed look log-likelihood ratios in misses' worth, ``tanh``-squashed into
      ``[-1, 1]`` (:mod:`csc_env.envs.observation`).
    Default (``env.obs_mode: flat``) a flat ``Box`` of ``4 K^2 + G^2 + 6`` float32 values (1834
    by default; ``+ 1`` with ``last_turn``, ``+ 6 n`` with ``teammates``, ``+ K^2`` with
    ``evidence``) in that order;
    ``env.obs_mode: dict`` gives a ``Dict`` of the parts for CNN policies. The size depends on
    ``K``, ``G`` and those options only, never on the grid, so a policy trained on a small
    region runs on the paper's.

State (``state()``, ``state_space``):
    A fixed-size global state for centralised critics: the mean team uncertainty over the whole
    region in ``S x S`` blocks (``S = min(G, nx, ny)``, row 0 at the bottom), then every agent's
    ``x/W, y/H, cos psi, sin psi`` (agent by agent), then the remaining time fraction;
    ``S^2 + 4 N + 1`` float32 values.

Rewards (cooperative, per step; :mod:`csc_env.envs.task`):
    ``r = w_uncertainty * uncertainty + w_detection * detection + w_outside * outside`` with

    * ``uncertainty``: the drop of the team's summed uncertainty over its sub-area this step,
      divided by the region's initial summed uncertainty ``Phi_O(0)``. With the default team
      credit a team's per-agent return over a mission equals its ``q_Si`` (Table 1) and one
      agent per team adds up to ``f2``. ``env.reward.team_credit < 1`` blends in each agent's
      share of its team's looks. ``env.reward.credit: difference`` gives each agent instead the
      team's drop minus the drop had its own looks of the step been absent (a difference
      reward, ``docs/env.md``); returns then no longer add up to ``f2``.
    * ``detection``: targets newly sighted by the agent's team this step.
    * ``outside``: ``-1`` per step outside the own sub-area.

    The weights are ``env.reward.w_*`` (defaults ``1, 0, 0``); the unweighted terms are in
    ``infos[agent]["reward_<term>"]``.

Infos (the same keys at reset and at every step, numbers only; :data:`INFO_KEYS`):
    ``team``; ``reflections`` (this agent's wall reflections so far this episode);
    ``TimeLimit.truncated`` (True on the final step, for SB3's bootstrapping, and at reset,
    where it tells that the previous episode ended by its time limit: SuperSuit merges reset
    infos over the final step's); ``q_team`` (the
    agent's team's ``q_Si`` so far, from the core's running sums; on the final step equal to the
    metrics' ``q`` to rounding); ``f2`` (``sum q_Si`` so
    far); ``detected_sighting`` (targets sighted so far); ``reward_uncertainty``,
    ``reward_detection``, ``reward_outside`` (this step's unweighted reward terms). Libraries
    such as TorchRL build their info specs from the reset infos, so no key appears later.
    After the final step ``env.metrics`` holds the mission's metrics
    (:class:`~csc_env.core.MissionMetrics` as a dict: ``f1, f2, q, ratio, g1, g2,
    detected_sighting, detected_belief, false_belief, n_targets, first_detection_s`` (None for
    targets never seen), ``reflections, feasible``); it is None while a mission runs.

Episodes:
    End by truncation after ``t_f / dt`` steps (``max_cycles``); ``terminations`` stay False.
    After the final step ``env.agents`` is empty and ``step({})`` returns empty dicts.

Seeding (:func:`csc_env.core.episode_seeds`, shared with the RL vector adapter):
    ``reset(seed=s)`` starts stream ``s`` at episode 0; each later ``reset()`` without a seed
    advances to the next episode of the stream, so the worlds keep changing but the whole
    sequence is reproducible. An env never seeded uses stream ``world_seed`` of the config.
    Stream worlds are drawn from ``[2**31, 2**32)``; ``reset(options={"world_seed": w,
    "sensor_seed": z})`` flies an explicit world instead (held-out evaluation on worlds
    ``0, 1, ...`` that training never sees); either key alone keeps the stream's value for the
    other. Other option keys are ignored with a warning. ``env.world_seed`` and
    ``env.sensor_seed`` tell what the current episode flies.

Render:
    ``render_mode="rgb_array"``: ``render()`` returns an ``(H, W, 3)`` uint8 image of the region
    with the team uncertainty map, sub-area borders, the UAVs with their footprints and trails,
    and the targets found and not yet found. ``"human"`` shows the same in a matplotlib window
    (on a machine without a display it warns once and draws nothing). See
    :mod:`csc_env.envs.render`.

Version history:
    * ``csc_v0``: first release.
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Mapping, Optional

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec

from csc_env.config import ConfigError, CSCConfig, load_config
from csc_env.config.limits import check_size
from csc_env.core.simulation import Simulation, episode_seeds
from csc_env.envs.observation import (N_STATE, N_TEAMMATE, N_WINDOW_CHANNELS,
                                      observation_builder_for)
from csc_env.envs.render import Renderer
from csc_env.envs.task import REWARD_TERMS, SearchTask

__all__ = ["CSCParallelEnv", "parallel_env", "env", "raw_env", "make_config", "INFO_KEYS"]

_KNOWN_OPTIONS = ("world_seed", "sensor_seed")
#: the per-agent reward terms in the infos, one key per term of :data:`csc_env.envs.task.REWARD_TERMS`
_TERM_KEYS = tuple(f"reward_{k}" for k in REWARD_TERMS)
#: the keys of every agent's infos, at reset and every step (numbers only; see "Infos")
INFO_KEYS = ("team", "reflections", "TimeLimit.truncated", "q_team", "f2",
             "detected_sighting") + _TERM_KEYS


def make_config(config: "str | Mapping[str, Any] | CSCConfig | None" = None,
                overrides: Optional[Mapping[str, Any]] = None,
                max_cycles: Optional[int] = None, **kwargs: Any) -> CSCConfig:
    """The validated config an env built with these arguments uses.

    Args:
        config: YAML path, nested dict, :class:`CSCConfig` or ``None`` (paper defaults).
        overrides: dotted-path overrides (``{"fusion.mode": "sum"}``).
        max_cycles: steps per episode; sets ``mission.duration_s = max_cycles * mission.dt_s``.
        **kwargs: overrides with ``__`` as the separator (``fusion__mode="sum"``).

    Raises:
        ConfigError: a bad value, naming the field.
    """
    merged = dict(overrides or {})
    for key, value in kwargs.items():
        merged[key.replace("__", ".")] = value
    cfg = load_config(config, overrides=merged)
    if max_cycles is not None:
        if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
            raise ConfigError(f"max_cycles must be a positive integer, got {max_cycles!r}")
        cfg = cfg.replace(**{"mission.duration_s": int(max_cycles) * cfg.mission.dt_s})
    return cfg


class CSCParallelEnv(ParallelEnv):
    """The search-and-coverage ``ParallelEnv`` (``csc_v0``); see the module docstring.

    Args:
        config: YAML path, nested dict, :class:`CSCConfig` or ``None`` (paper defaults).
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``.
        overrides: dotted-path config overrides.
        max_cycles: steps per episode (default ``t_f / dt``).
        **kwargs: overrides with ``__`` as separator (``fusion__mode="sum"``).

    Attributes:
        cfg: the validated config. sim: the core :class:`Simulation` (batch 1).
        task: the :class:`SearchTask`. builder: the :class:`ObservationBuilder`.
        world_seed, sensor_seed: seeds of the current episode.
    """

    metadata = {"name": "csc_v0", "render_modes": ["rgb_array", "human"],
                "is_parallelizable": True, "render_fps": 10}

    def __init__(self, config: "str | Mapping[str, Any] | CSCConfig | None" = None,
                 render_mode: Optional[str] = None,
                 overrides: Optional[Mapping[str, Any]] = None,
                 max_cycles: Optional[int] = None, **kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.cfg = cfg = make_config(config, overrides=overrides, max_cycles=max_cycles, **kwargs)
        check_size(cfg, what="csc_v0", observations=True)  # before any array or space is built
        self.sim = sim = Simulation(cfg, batch=1, record=True)
        self.task = SearchTask(sim, cfg.env.reward)
        self.builder = observation_builder_for(sim)
        self.max_cycles = sim.n_steps
        n = sim.n_agents
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self.agents: list = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._team = [int(t) for t in sim.layout.team_of_agent]
        self._psi_max = float(cfg.uav.turn_rate_max_rad_s)
        self._dict_obs = cfg.env.obs_mode == "dict"
        self._discrete = cfg.env.action_mode == "discrete"

        # ---- spaces: built once, returned as the same objects every call
        if self._discrete:
            n_act = int(cfg.env.n_discrete_actions)
            self._turn_rates = np.linspace(-self._psi_max, self._psi_max, n_act)
        g = sim.grid
        reflect_keeps_inside = (cfg.uav.boundary == "reflect"
                                and sim.speed * sim.dt <= min(g.width, g.height))
        margin = 0.0 if reflect_keeps_inside else sim.speed * sim.dt * sim.n_steps
        mx, my = margin / g.width, margin / g.height
        b = self.builder
        st_low = np.array([-mx, -my, -1.0, -1.0, 0.0, 0.0], dtype=np.float32)
        st_high = np.array([1.0 + mx, 1.0 + my, 1.0, 1.0, max(1.0, sim.speed / b.speed_max), 1.0],
                           dtype=np.float32)
        assert st_low.shape == (N_STATE,)
        # teammates: offsets bounded by the region's diagonal (plus the flight beyond the walls)
        reach = math.hypot(g.width + 2 * margin, g.height + 2 * margin) / b.offset_unit
        mate_high = np.array([1.0, reach, reach, 1.0, 1.0, 1.0], dtype=np.float32)
        mate_low = np.array([0.0, -reach, -reach, -1.0, -1.0, -1.0], dtype=np.float32)
        assert mate_low.shape == (N_TEAMMATE,)
        parts = {
            "window": (np.zeros((N_WINDOW_CHANNELS, b.K, b.K)),
                       np.ones((N_WINDOW_CHANNELS, b.K, b.K))),
            "coarse": (np.zeros((1, b.G, b.G)), np.ones((1, b.G, b.G))),
            "state": (st_low, st_high),
        }
        if b.last_turn:
            parts["last_turn"] = (-np.ones(1), np.ones(1))
        if b.n_teammates:
            parts["teammates"] = (np.tile(mate_low, (b.n_teammates, 1)),
                                  np.tile(mate_high, (b.n_teammates, 1)))
        if b.evidence:
            parts["evidence"] = (-np.ones((1, b.K, b.K)), np.ones((1, b.K, b.K)))
        if self._dict_obs:
            obs_space = spaces.Dict({k: spaces.Box(lo.astype(np.float32), hi.astype(np.float32),
                                                   dtype=np.float32)
                                     for k, (lo, hi) in parts.items()})
        else:
            low = np.concatenate([lo.ravel() for lo, _ in parts.values()]).astype(np.float32)
            high = np.concatenate([hi.ravel() for _, hi in parts.values()]).astype(np.float32)
            assert low.shape == (b.size,)
            obs_space = spaces.Box(low, high, dtype=np.float32)
        # each agent gets its own (equal) space objects, so seeding one does not seed another
        self._action_spaces = {a: (spaces.Discrete(len(self._turn_rates)) if self._discrete
                                   else spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32))
                               for a in self.possible_agents}
        self._observation_spaces = {a: (obs_space if i == 0 else _copy_space(obs_space))
                                    for i, a in enumerate(self.possible_agents)}

        # ---- global state layout
        self._state_grid = int(min(cfg.env.obs_coarse, g.nx, g.ny))
        S = self._state_grid
        self._row_starts = -((-np.arange(S) * g.ny) // S)  # ceil(k ny / S): first row of block k
        self._col_starts = -((-np.arange(S) * g.nx) // S)
        self._block_cells = np.outer(np.diff(np.append(self._row_starts, g.ny)),
                                     np.diff(np.append(self._col_starts, g.nx))).astype(np.float64)
        s_low = np.concatenate([np.zeros(S * S), np.tile([-mx, -my, -1.0, -1.0], n), [0.0]])
        s_high = np.concatenate([np.ones(S * S), np.tile([1.0 + mx, 1.0 + my, 1.0, 1.0], n), [1.0]])
        self.state_space = spaces.Box(s_low.astype(np.float32), s_high.astype(np.float32),
                                      dtype=np.float32)

        # ---- seeding
        self._stream = int(cfg.world_seed)
        self._episode = -1  # the first reset() without a seed flies episode 0
        self.world_seed: Optional[int] = None
        self.sensor_seed: Optional[int] = None
        self._has_reset = False
        self.metrics: Optional[dict] = None
        self._trail: list = []
        self._renderer = None

    # ------------------------------------------------------------------ spaces
    def _unknown_agent(self, agent: Any, where: str = "") -> ValueError:
        return ValueError(f"unknown agent {agent!r}{where}; agents are uav_0 .. "
                          f"uav_{len(self.possible_agents) - 1}")

    def observation_space(self, agent: str) -> spaces.Space:
        """The observation space of ``agent`` (the same object every call)."""
        try:
            return self._observation_spaces[agent]
        except KeyError:
            raise self._unknown_agent(agent) from None

    def action_space(self, agent: str) -> spaces.Space:
        """The action space of ``agent`` (the same object every call)."""
        try:
            return self._action_spaces[agent]
        except KeyError:
            raise self._unknown_agent(agent) from None

    # ------------------------------------------------------------------ reset
    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start a new mission; see "Seeding" in the module docstring.

        Returns:
            ``(observations, infos)`` keyed by agent.
        """
        # validate everything before changing any state
        if seed is not None and not _is_seed(seed):
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        options = dict(options or {})
        for key in _KNOWN_OPTIONS:
            if key in options and not _is_seed(options[key]):
                raise ValueError(f"options[{key!r}] must be a non-negative integer, "
                                 f"got {options[key]!r}")
        unknown = [k for k in options if k not in _KNOWN_OPTIONS]
        if unknown:
            warnings.warn(f"csc_v0 reset: ignoring unknown options {unknown}; "
                          f"known: {list(_KNOWN_OPTIONS)}", stacklevel=2)
        if seed is not None:
            self._stream, self._episode = int(seed), 0
        else:
            self._episode += 1
        world_seed, sensor_seed = episode_seeds(self._stream, self._episode)
        world_seed = int(options.get("world_seed", world_seed))
        sensor_seed = int(options.get("sensor_seed", sensor_seed))
        self.world_seed, self.sensor_seed = world_seed, sensor_seed
        self.sim.reset(world_seeds=[world_seed], sensor_seeds=[sensor_seed])
        self.task.reset()
        self.agents = self.possible_agents[:]
        self._has_reset = True
        if self.render_mode is not None:
            self._trail = [self.sim.pos[0].copy()]
        self.metrics = None
        # TimeLimit.truncated is True at reset: the previous episode ended by its time limit (the
        # only way episodes end), and SuperSuit's vector env merges the reset infos over the
        # final step's, where SB3 reads the flag to bootstrap
        infos = self._infos(np.zeros(len(self.agents), dtype=np.int64),
                            np.zeros((len(REWARD_TERMS), len(self.agents))), True)
        obs = self._observations()
        if self.render_mode == "human":
            self.render()
        return obs, infos

    # ------------------------------------------------------------------ step
    def step(self, actions: Mapping[str, Any]):
        """Advance the mission by ``dt`` with one action per live agent.

        Returns:
            ``(observations, rewards, terminations, truncations, infos)`` keyed by agent.

        Raises:
            ValueError: an unknown agent, a missing live agent, an action of the wrong shape,
                NaN/infinite or (discrete) not an integer in range; the message names the agent.
            RuntimeError: ``step`` before the first ``reset``.
        """
        if not self._has_reset:
            raise RuntimeError("csc_v0: call reset() before step()")
        if not self.agents:
            if actions:
                raise ValueError(f"the episode is over (no live agents) but actions were given for "
                                 f"{sorted(actions)[:5]}; call reset()")
            return {}, {}, {}, {}, {}
        u = self._turn_rates_from(actions)
        sim = self.sim
        sim.step(u[None])
        total, terms = self.task.rewards()
        if self.render_mode is not None:
            self._trail.append(sim.pos[0].copy())
        agents = self.agents
        done = sim.done
        obs = self._observations()
        rewards = dict(zip(agents, total[0].tolist()))
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, done)
        if done:
            m = sim.metrics(0).as_dict()
            m.pop("mean_uncertainty", None)
            self.metrics = {k: (list(v) if isinstance(v, (list, np.ndarray)) else v)
                            for k, v in m.items()}
        infos = self._infos(sim.reflections[0], np.stack([terms[k][0] for k in REWARD_TERMS]),
                            done)
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rewards, terminations, truncations, infos

    def _infos(self, reflections: np.ndarray, terms: np.ndarray, done: bool) -> dict:
        """Per-agent infos: the keys of :data:`INFO_KEYS`, numbers only, at reset and every step.

        ``terms`` is ``(len(REWARD_TERMS), N)``. ``q_team`` comes from the core's running team
        sums (on the final step it equals ``env.metrics["q"]`` to rounding, ~1e-15).
        """
        sim = self.sim
        q_team = (sim.team_phi_sum0[0] - sim.team_phi_sum[0]) / sim.region_phi_sum0[0]
        q = q_team.tolist()
        f2 = float(sum(q))
        sighted = int((sim.first_sight[0, :int(sim.n_targets[0])] >= 0).sum())
        refl = np.asarray(reflections).tolist()
        cols = np.asarray(terms, dtype=np.float64).tolist()
        names = _TERM_KEYS
        infos = {}
        for i, (a, t) in enumerate(zip(self.agents, self._team)):
            info = {"team": t, "reflections": refl[i], "TimeLimit.truncated": done,
                    "q_team": q[t], "f2": f2, "detected_sighting": sighted}
            for name, col in zip(names, cols):
                info[name] = col[i]
            infos[a] = info
        return infos

    def _turn_rates_from(self, actions: Mapping[str, Any]) -> np.ndarray:
        """``(N,)`` turn rates (rad/s) from an action dict, validated; errors name the agent."""
        agents = self.agents
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict keyed by agent name, got {type(actions).__name__}")
        if len(actions) != len(agents) or any(a not in actions for a in agents):
            for a in actions:
                if a not in self._index:
                    raise self._unknown_agent(a, " in actions")
            missing = [a for a in agents if a not in actions]
            if missing:
                raise ValueError(f"missing action for agent {missing[0]!r}"
                                 + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""))
        vals = [actions[a] for a in agents]
        n = len(agents)
        try:
            arr = np.asarray(vals, dtype=np.float64)
        except (ValueError, TypeError):
            arr = None
        if arr is None or arr.shape not in ((n,), (n, 1)):
            arr = np.array([self._one_action(a, v) for a, v in zip(agents, vals)])
        arr = arr.reshape(n)
        if not np.isfinite(arr).all():
            i = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise ValueError(f"action of agent {agents[i]!r} is not finite: {vals[i]!r}")
        if self._discrete:
            k = arr.astype(np.int64)
            bad = (k != arr) | (k < 0) | (k >= len(self._turn_rates))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(f"action of agent {agents[i]!r} must be an integer in "
                                 f"[0, {len(self._turn_rates) - 1}], got {vals[i]!r}")
            return self._turn_rates[k]
        # the core clips the turn rate to [-psi_dot_max, psi_dot_max] (eq. 10): |a| > 1 saturates
        return arr * self._psi_max

    def _one_action(self, agent: str, value: Any) -> float:
        try:
            a = np.asarray(value, dtype=np.float64)
        except (ValueError, TypeError):
            raise ValueError(f"action of agent {agent!r} must be a number, got {value!r}") from None
        if a.shape not in ((), (1,)):
            raise ValueError(f"action of agent {agent!r} has shape {a.shape}; expected (1,)")
        return float(a.reshape(()))

    # ------------------------------------------------------------------ observations
    def _observations(self) -> dict:
        flat = self.builder.build()[0]  # fresh (N, D) array: earlier observations stay valid
        if not self._dict_obs:
            return dict(zip(self.agents, flat))
        parts = self.builder.split(flat)
        return {a: {k: v[i] for k, v in parts.items()} for i, a in enumerate(self.agents)}

    def state(self) -> np.ndarray:
        """The global state (see "State" in the module docstring), float32 ``(S^2 + 4 N + 1,)``."""
        if not self._has_reset:
            raise RuntimeError("csc_v0: call reset() before state()")
        sim = self.sim
        phi = sim.team_uncertainty()[0]
        blocks = np.add.reduceat(np.add.reduceat(phi, self._row_starts, axis=0),
                                 self._col_starts, axis=1) / self._block_cells
        g = sim.grid
        pose = np.empty((sim.n_agents, 4))
        pose[:, 0] = sim.pos[0, :, 0] / g.width
        pose[:, 1] = sim.pos[0, :, 1] / g.height
        pose[:, 2] = np.cos(sim.heading[0])
        pose[:, 3] = np.sin(sim.heading[0])
        remaining = (sim.n_steps - sim.k) / sim.n_steps
        return np.concatenate([blocks.ravel(), pose.ravel(), [remaining]]).astype(np.float32)

    # ------------------------------------------------------------------ render
    def render(self):
        """Render the current frame (see "Render" in the module docstring)."""
        if self.render_mode is None:
            warnings.warn("csc_v0: render() called without a render_mode; pass "
                          "render_mode='rgb_array' or 'human' to the constructor", stacklevel=2)
            return None
        if not self._has_reset:
            raise RuntimeError("csc_v0: call reset() before render()")
        if self._renderer is None:

            self._renderer = Renderer(self.sim, fps=self.metadata["render_fps"])
        trail = np.stack(self._trail) if self._trail else self.sim.pos[0][None]
        if self.render_mode == "rgb_array":
            return self._renderer.rgb_array(trail)
        self._renderer.show(trail)
        return None

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _is_seed(value: Any) -> bool:
    return (not isinstance(value, bool)) and isinstance(value, (int, np.integer)) and value >= 0


def _copy_space(space: spaces.Space) -> spaces.Space:
    if isinstance(space, spaces.Dict):
        return spaces.Dict({k: _copy_space(v) for k, v in space.spaces.items()})
    return spaces.Box(space.low.copy(), space.high.copy(), dtype=space.dtype)


def parallel_env(config: "str | Mapping[str, Any] | CSCConfig | None" = None,
                 render_mode: Optional[str] = None,
                 overrides: Optional[Mapping[str, Any]] = None, **kwargs: Any) -> CSCParallelEnv:
    """The ``csc_v0`` ``ParallelEnv`` (arguments: see the module docstring)."""
    return CSCParallelEnv(config, render_mode=render_mode, overrides=overrides, **kwargs)


def raw_env(config: "str | Mapping[str, Any] | CSCConfig | None" = None,
            render_mode: Optional[str] = None,
            overrides: Optional[Mapping[str, Any]] = None, **kwargs: Any):
    """The AEC version without wrappers: ``parallel_to_aec(parallel_env(...))``."""
    return parallel_to_aec(parallel_env(config, render_mode=render_mode, overrides=overrides, **kwargs))


def env(config: "str | Mapping[str, Any] | CSCConfig | None" = None,
        render_mode: Optional[str] = None,
        overrides: Optional[Mapping[str, Any]] = None, **kwargs: Any):
    """The AEC version, wrapped like PettingZoo's own envs (order enforcing).

    PettingZoo's out-of-bounds wrappers are not added: the parallel env already clips the turn
    rate (eq. 10) and rejects NaN, wrong-shaped or out-of-range actions with an error naming the
    agent, when the cycle's last agent has acted.
    """
    return wrappers.OrderEnforcingWrapper(
        raw_env(config, render_mode=render_mode, overrides=overrides, **kwargs))
