"""A stable-baselines3 ``VecEnv`` over a batch of csc-env missions stepped as one batch in the core.

Parameter sharing: every UAV of every copy is one SB3 "env", so ``num_envs = B * N`` and one
policy acts for all of them, each on its own observation (decentralised execution). Env index
``e = b * N + i`` is agent ``i`` (``uav_i``) of copy ``b``.

The adapter only wires the shared pieces together, exactly like the PettingZoo env:
:class:`csc_env.core.Simulation` (``batch = B``), :class:`csc_env.envs.observation.ObservationBuilder`
and :class:`csc_env.envs.task.SearchTask`. One ``step`` is one ``Simulation.step`` of all copies; there
is no Python loop over copies or agents in it (only the ``infos`` list SB3 requires is built).

Seeding (the convention of :func:`csc_env.core.episode_seeds`): episode ``e`` of copy ``c`` of
an adapter seeded ``s`` flies the world and sensor seeds ``episode_seeds(s, e, copy=c)``, so
copy 0 flies the same worlds as the PettingZoo env reset with ``seed=s`` (and reset again
without a seed), and copies never replay each other's worlds. World seeds drawn this way are
``>= 2**31``, so explicit evaluation seeds below that are never trained on.

Episodes have a fixed horizon and no agent dies, so all copies end together: the adapter
auto-resets, puts the last observation in ``infos[e]["terminal_observation"]``, sets
``infos[e]["TimeLimit.truncated"] = True`` (SB3 then bootstraps from the value of that
observation) and ``infos[e]["episode"] = {"r", "l", "t", "f2", "detections"}`` (SB3 logs ``r``
and ``l`` as ``rollout/ep_rew_mean`` / ``ep_len_mean``; :mod:`csc_train.sb3.ppo` logs the others).
"""

from __future__ import annotations

import time
from typing import Any, Optional, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

import csc_env
from csc_env.config import CSCConfig, load_config
from csc_env.core import Simulation, episode_seeds
from csc_env.envs.observation import ObservationBuilder
from csc_env.envs.task import SearchTask

__all__ = ["CSCVecEnv", "make_spaces", "action_to_unit"]


def make_spaces(cfg: CSCConfig) -> tuple[spaces.Box, spaces.Space]:
    """Observation and action space of one UAV: those of the PettingZoo env for ``cfg``.

    Taken from :func:`csc_env.parallel_env` itself, so a model trained through this adapter and
    one trained through SuperSuit over the env have identical spaces (docs/model.md §10): a flat
    ``Box`` of ``4 K^2 + G^2 + 6`` values, and ``Box(-1, 1, (1,))`` or ``Discrete(n)`` actions.
    """

    env = csc_env.parallel_env(cfg)
    obs, act = env.observation_space("uav_0"), env.action_space("uav_0")
    env.close()
    return obs, act


def action_to_unit(actions: np.ndarray, action_space: spaces.Space) -> np.ndarray:
    """Actions of a batch of agents as normalised turn rates in ``[-1, 1]``.

    Continuous actions are clipped to ``[-1, 1]`` (the turn-rate clip of eq. 10); discrete
    index ``j`` of ``n`` maps to ``-1 + 2 j / (n - 1)``.
    """
    a = np.asarray(actions)
    if isinstance(action_space, spaces.Discrete):
        n = int(action_space.n)
        idx = a.reshape(-1).astype(np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            bad = int(np.flatnonzero((idx < 0) | (idx >= n))[0])
            raise ValueError(f"action of env {bad}: discrete index {idx[bad]} outside [0, {n - 1}]")
        return -1.0 + 2.0 * idx / (n - 1)
    a = a.reshape(-1).astype(np.float64)
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ValueError(f"action of env {bad} is not finite: {a[bad]}")
    return np.clip(a, -1.0, 1.0)


class CSCVecEnv(VecEnv):
    """``B`` copies of a csc-env mission as one SB3 ``VecEnv`` of ``B * N`` agents.

    Args:
        config: a config, a YAML path or a mapping (see :func:`csc_env.config.load_config`).
        n_copies: number of missions ``B`` stepped together.
        seed: stream seed ``s`` (``None``: fresh entropy); see the module docstring.
        overrides: dotted-path config overrides.
        speed_max: the speed normalising ``v`` in the observations (default the config's
            ``bounds.speed_m_s`` upper bound; a fine-tuned clone keeps the one it was trained on).
    """

    metadata = {"render_modes": []}

    def __init__(self, config: Any = "configs/small.yaml", n_copies: int = 8,
                 seed: Optional[int] = None, overrides: Optional[dict] = None,
                 speed_max: Optional[float] = None):
        if int(n_copies) < 1:
            raise ValueError(f"n_copies must be >= 1, got {n_copies}")
        self.cfg = load_config(config, overrides=overrides)
        if self.cfg.env.obs_mode != "flat":
            raise ValueError("CSCVecEnv supports env.obs_mode 'flat' only (MlpPolicy); "
                             f"got {self.cfg.env.obs_mode!r}")
        self.n_copies = int(n_copies)
        self.sim = Simulation(self.cfg, batch=self.n_copies, record=False)
        self.n_agents = self.sim.n_agents
        self.builder = ObservationBuilder(self.sim, self.cfg.env, speed_max=float(
            self.cfg.bounds.speed_m_s[1] if speed_max is None else speed_max))
        self.task = SearchTask(self.sim, self.cfg.env.reward)
        obs_space, act_space = make_spaces(self.cfg)
        self.render_mode = None
        super().__init__(self.n_copies * self.n_agents, obs_space, act_space)
        self.agents = [f"uav_{i}" for i in range(self.n_agents)]
        self.team_of_agent = self.sim.layout.team_of_agent.copy()
        self._turn_rate_max = float(self.cfg.uav.turn_rate_max_rad_s)
        self._stream_seed = self._fresh_seed() if seed is None else self._check_seed(seed)
        self.episode = -1  # episode index of the copies in flight (-1 before the first reset)
        self._next_episode = 0  # episode index of the next (auto-)reset
        self._actions: Optional[np.ndarray] = None
        self._returns = np.zeros((self.n_copies, self.n_agents))
        self._t_start = time.perf_counter()
        self.episodes_done = 0

    # ------------------------------------------------------------------ seeding
    @staticmethod
    def _check_seed(seed: Any) -> int:
        s = int(seed)
        if s < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        return s

    @staticmethod
    def _fresh_seed() -> int:
        return int(np.random.SeedSequence().entropy % (2**32))

    @property
    def stream_seed(self) -> int:
        """The stream seed ``s`` of the episodes flown since the last (re)seed."""
        return self._stream_seed

    def seed(self, seed: Optional[int] = None) -> list[Optional[int]]:
        """Start stream ``seed`` at the next :meth:`reset` (SB3 calls this from ``PPO(seed=)``).

        Returns the stream seed once per env index (SB3's convention of one entry per env).
        """
        self._stream_seed = self._fresh_seed() if seed is None else self._check_seed(seed)
        self._next_episode = 0
        return [self._stream_seed] * self.num_envs

    def episode_seeds(self, episode: int) -> tuple[list[int], list[int]]:
        """World and sensor seeds of every copy for episode ``episode`` of the current stream."""
        pairs = [episode_seeds(self._stream_seed, episode, copy=c) for c in range(self.n_copies)]
        return [w for w, _ in pairs], [z for _, z in pairs]

    def _start_episode(self) -> np.ndarray:
        self.episode = self._next_episode
        self._next_episode += 1
        worlds, sensors = self.episode_seeds(self.episode)
        self.sim.reset(world_seeds=worlds, sensor_seeds=sensors)
        self.task.reset()
        self._returns[:] = 0.0
        self._t_start = time.perf_counter()
        return self._observe()

    def _observe(self) -> np.ndarray:
        # a fresh array every call: SB3 keeps the previous one as _last_obs for the buffer
        return self.builder.build().reshape(self.num_envs, -1)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> np.ndarray:
        """Start the next episode of the stream: episode 0 after :meth:`seed` or construction."""
        obs = self._start_episode()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        if a.shape[0] != self.num_envs:
            raise ValueError(f"actions: expected {self.num_envs} rows (one per agent of every "
                             f"copy), got shape {a.shape}")
        self._actions = a

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        if not self.sim.worlds:
            raise RuntimeError("step before reset()")
        unit = action_to_unit(self._actions, self.action_space)
        self._actions = None
        self.sim.step((unit * self._turn_rate_max).reshape(self.n_copies, self.n_agents))
        reward, _ = self.task.rewards()
        self._returns += reward
        rew = reward.reshape(-1).astype(np.float32)
        if not self.sim.done:
            dones = np.zeros(self.num_envs, dtype=bool)
            return self._observe(), rew, dones, [{} for _ in range(self.num_envs)]
        terminal = self._observe()
        infos = self._episode_infos(terminal)
        self.episodes_done += 1
        obs = self._start_episode()
        return obs, rew, np.ones(self.num_envs, dtype=bool), infos

    def _episode_infos(self, terminal: np.ndarray) -> list[dict]:
        sim = self.sim
        # f2 = sum_i q_Si = sum_i (Phi_Si(0) - Phi_Si(t_f)) / Phi_O(0) (Table 1), all copies at once
        f2 = (sim.team_phi_sum0 - sim.team_phi_sum).sum(axis=1) / sim.region_phi_sum0
        detections = (sim.first_sight >= 0).sum(axis=1)
        length = sim.n_steps
        wall = time.perf_counter() - self._t_start
        ret = self._returns.reshape(-1)
        infos = []
        for e in range(self.num_envs):
            b = e // self.n_agents
            infos.append({
                "terminal_observation": terminal[e],
                "TimeLimit.truncated": True,
                "episode": {"r": float(ret[e]), "l": length, "t": round(wall, 6),
                            "f2": float(f2[b]), "detections": int(detections[b]),
                            "copy": b, "agent": e % self.n_agents},
            })
        return infos

    def close(self) -> None:
        self.sim.worlds = []

    # ------------------------------------------------------------------ attributes
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of the adapter (all agents share it), once per selected env index."""
        idx = list(self._get_indices(indices))
        if attr_name == "render_mode":
            return [None] * len(idx)
        if attr_name == "team":
            return [int(self.team_of_agent[e % self.n_agents]) for e in idx]
        if attr_name == "agent":
            return [self.agents[e % self.n_agents] for e in idx]
        if attr_name == "copy":
            return [e // self.n_agents for e in idx]
        value = getattr(self, attr_name)
        return [value] * len(idx)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the adapter; it is shared, so only all indices at once."""
        idx = list(self._get_indices(indices))
        if len(idx) != self.num_envs:
            raise ValueError(f"set_attr({attr_name!r}): the {self.num_envs} agents share one "
                             "simulation, so attributes can only be set for all of them")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call a method of the adapter once and return its result for each selected index."""
        idx = list(self._get_indices(indices))
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """No gymnasium wrappers inside: ``False`` for every index."""
        return [False] * len(list(self._get_indices(indices)))

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        return [None] * self.num_envs
