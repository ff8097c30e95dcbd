"""A batched TorchRL env over csc-env: ``B`` missions stepped as one batch in the core.

TorchRL's generic ``PettingZooWrapper(env=csc_env.parallel_env(cfg), return_state=True)``
works (the env's infos have the same numeric keys at reset and every step), but it steps one
mission at a time with a Python loop over agents. :class:`CSCTorchRLEnv` is the project's fast
path, the TorchRL twin of :class:`csc_train.sb3.vec_env.CSCVecEnv`: one ``Simulation`` of ``batch = B``,
one ``step`` = one core step of all copies, no loop over copies or agents.

Its tensordicts have the wrapper's layout, with batch size ``(B,)``: one agent group ``"uav"``
of the ``N`` UAVs holding ``observation (B, N, D)``, ``action`` (``(B, N, 1)`` continuous in
``[-1, 1]`` or ``(B, N)`` discrete indices), ``reward (B, N, 1)``, ``done / terminated /
truncated (B, N, 1)`` and ``info`` (the env's :data:`csc_env.envs.csc_v0.INFO_KEYS`, ``(B, N)``
float32); at the root ``state (B, S^2 + 4N + 1)`` (the env's ``state()``) and ``done /
terminated / truncated (B, 1)``. Copy ``b`` equals a ``PettingZooWrapper`` over the env flying
the same world and sensor seeds (tested).

Seeding (:func:`csc_env.core.episode_seeds`): after ``set_seed(s)`` episode ``e`` of copy ``c``
flies ``episode_seeds(s, e, copy=c)``, so copy 0 flies the worlds of the env reset with
``seed=s`` and then reset again without one. All copies end together (a fixed horizon, no agent
dies), so a reset always resets every copy.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from csc_env.extras import require

require("marl", what="the TorchRL env")

import torch  # noqa: E402
from tensordict import TensorDict, TensorDictBase  # noqa: E402
from torchrl.data import Categorical, Composite, Unbounded  # noqa: E402
from torchrl.envs import EnvBase  # noqa: E402

# TorchRL's own gym -> spec conversion has no public name; the [marl] extra pins torchrl to the
# tested 0.11 line and tests/test_marl_torchrl.py::test_private_spec_transform_is_pinned fails
# first if either changes
from torchrl.envs.libs.gym import _gym_to_torchrl_spec_transform  # noqa: E402

import csc_env
from csc_env.config import load_config  # noqa: E402
from csc_env.core import Simulation, episode_seeds  # noqa: E402
from csc_env.envs.csc_v0 import INFO_KEYS  # noqa: E402
from csc_env.envs.observation import ObservationBuilder  # noqa: E402
from csc_env.envs.task import REWARD_TERMS, SearchTask  # noqa: E402

__all__ = ["CSCTorchRLEnv", "GROUP"]

#: the one agent group (the wrapper's default group of agents ``uav_0 .. uav_{N-1}``)
GROUP = "uav"


class CSCTorchRLEnv(EnvBase):
    """``B`` csc-env missions as one TorchRL env with batch size ``(B,)``.

    Args:
        config: a config, a YAML path or a mapping (see :func:`csc_env.config.load_config`);
            ``env.obs_mode`` must be ``flat``.
        n_copies: missions ``B`` stepped together.
        seed: stream seed (``None``: fresh entropy); see the module docstring.
        overrides: dotted-path config overrides.
        device: torch device of the tensordicts (the core runs on the CPU).
        return_state: include the global ``state`` (centralised critics); ``False`` saves its
            cost per step for decentralised learners (IPPO).
    """

    def __init__(self, config: Any = "configs/small.yaml", n_copies: int = 8,
                 seed: Optional[int] = None, overrides: Optional[dict] = None,
                 device: Any = "cpu", return_state: bool = True):
        if isinstance(n_copies, bool) or int(n_copies) < 1:
            raise ValueError(f"n_copies must be >= 1, got {n_copies}")
        cfg = load_config(config, overrides=overrides)
        if cfg.env.obs_mode != "flat":
            raise ValueError("CSCTorchRLEnv supports env.obs_mode 'flat' only; "
                             f"got {cfg.env.obs_mode!r}")
        self.cfg = cfg
        self.return_state = bool(return_state)
        self.n_copies = B = int(n_copies)
        super().__init__(device=device, batch_size=torch.Size([B]))
        self.sim = sim = Simulation(cfg, batch=B, record=False)
        self.n_agents = N = sim.n_agents
        self.builder = ObservationBuilder(sim, cfg.env, speed_max=cfg.bounds.speed_m_s[1])
        self.task = SearchTask(sim, cfg.env.reward)
        self.agents = [f"uav_{i}" for i in range(N)]

        # spaces, state layout and turn rates: those of the PettingZoo env itself
        env = csc_env.parallel_env(cfg)
        obs_space, act_space = env.observation_space("uav_0"), env.action_space("uav_0")
        self._discrete = cfg.env.action_mode == "discrete"
        self._psi_max = float(cfg.uav.turn_rate_max_rad_s)
        self._turn_rates = (np.linspace(-self._psi_max, self._psi_max, int(act_space.n))
                            if self._discrete else None)
        self._row_starts, self._col_starts = env._row_starts, env._col_starts
        self._block_cells = env._block_cells
        state_space = env.state_space
        env.close()

        self.team = torch.as_tensor(sim.layout.team_of_agent, dtype=torch.long)
        self._team_np = sim.layout.team_of_agent.astype(np.int64)
        self._team_f = self.team.to(torch.float32).expand(B, N).contiguous()
        self._term_keys = tuple(f"reward_{k}" for k in REWARD_TERMS)

        def per_agent(spec):
            return torch.stack([spec.clone() for _ in range(N)], dim=0)

        dev = self.device
        obs_spec = _gym_to_torchrl_spec_transform(obs_space, remap_state_to_observation=False,
                                                  device=dev)
        act_spec = _gym_to_torchrl_spec_transform(act_space, remap_state_to_observation=False,
                                                  categorical_action_encoding=True, device=dev)
        info_spec = Composite({k: Unbounded(shape=(N,), device=dev) for k in INFO_KEYS},
                              shape=(N,))
        group_obs = Composite({"observation": per_agent(obs_spec), "info": info_spec}, shape=(N,))
        flag = Categorical(n=2, shape=(N, 1), dtype=torch.bool, device=dev)
        root_flag = Categorical(n=2, shape=(1,), dtype=torch.bool, device=dev)
        obs_specs = {GROUP: group_obs}
        if self.return_state:
            obs_specs["state"] = _gym_to_torchrl_spec_transform(
                state_space, remap_state_to_observation=False, device=dev)
        self.full_observation_spec_unbatched = Composite(obs_specs)
        self.full_action_spec_unbatched = Composite(
            {GROUP: Composite({"action": per_agent(act_spec)}, shape=(N,))})
        self.full_reward_spec_unbatched = Composite(
            {GROUP: Composite({"reward": Unbounded(shape=(N, 1), device=dev)}, shape=(N,))})
        self.full_done_spec_unbatched = Composite({
            "done": root_flag.clone(), "terminated": root_flag.clone(),
            "truncated": root_flag.clone(),
            GROUP: Composite({"done": flag.clone(), "terminated": flag.clone(),
                              "truncated": flag.clone()}, shape=(N,)),
        })

        self._stream = self._fresh_seed() if seed is None else self._check_seed(seed)
        self._next_episode = 0
        self.episode = -1

    # ------------------------------------------------------------------ seeding
    @staticmethod
    def _check_seed(seed: Any) -> int:
        if isinstance(seed, bool) or int(seed) < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        return int(seed)

    @staticmethod
    def _fresh_seed() -> int:
        return int(np.random.SeedSequence().entropy % (2**32))

    def _set_seed(self, seed: Optional[int]) -> None:
        self._stream = self._fresh_seed() if seed is None else self._check_seed(seed)
        self._next_episode = 0

    @property
    def stream_seed(self) -> int:
        """The stream seed of the episodes flown since the last (re)seed."""
        return self._stream

    def episode_seeds(self, episode: int) -> tuple[list[int], list[int]]:
        """World and sensor seeds of every copy for episode ``episode`` of the stream."""
        pairs = [episode_seeds(self._stream, episode, copy=c) for c in range(self.n_copies)]
        return [w for w, _ in pairs], [z for _, z in pairs]

    # ------------------------------------------------------------------ reset / step
    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset")
            if not bool(mask.all()) and bool(mask.any()):
                raise RuntimeError("CSCTorchRLEnv: the copies share one clock, so a reset resets "
                                   "all of them; got a partial '_reset' mask")
        self.episode = self._next_episode
        self._next_episode += 1
        worlds, sensors = self.episode_seeds(self.episode)
        self.sim.reset(world_seeds=worlds, sensor_seeds=sensors)
        self.task.reset()
        B, N = self.n_copies, self.n_agents
        zeros = np.zeros((B, N))
        terms = {k: zeros for k in REWARD_TERMS}
        return self._output(reward=None, terms=terms, done=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        a = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        B, N = self.n_copies, self.n_agents
        if self._discrete:
            k = a.reshape(B, N).astype(np.int64)
            if k.size and (k.min() < 0 or k.max() >= len(self._turn_rates)):
                raise ValueError(f"discrete actions must be in [0, {len(self._turn_rates) - 1}]")
            u = self._turn_rates[k]
        else:
            u = a.reshape(B, N).astype(np.float64)
            if not np.isfinite(u).all():
                b, i = np.argwhere(~np.isfinite(u))[0]
                raise ValueError(f"action of copy {b}, agent uav_{i} is not finite: {u[b, i]}")
            u = u * self._psi_max  # the core clips to [-psi_dot_max, psi_dot_max] (eq. 10)
        self.sim.step(u)
        total, terms = self.task.rewards()
        return self._output(reward=total, terms=terms, done=bool(self.sim.done))

    def _output(self, reward: Optional[np.ndarray], terms: dict, done: bool) -> TensorDictBase:
        sim = self.sim
        B, N = self.n_copies, self.n_agents
        dev = self.device
        obs = torch.from_numpy(self.builder.build().reshape(B, N, -1))
        q = (sim.team_phi_sum0 - sim.team_phi_sum) / sim.region_phi_sum0[:, None]  # the env's
        sighted = ((sim.first_sight >= 0)
                   & (np.arange(sim.first_sight.shape[1]) < sim.n_targets[:, None])).sum(axis=1)
        # reset infos say TimeLimit.truncated = True, like the env's (see csc_v0 "Infos")
        trunc_info = torch.full((B, N), float(done or reward is None))
        info = {
            "team": self._team_f,
            "reflections": torch.as_tensor(sim.reflections, dtype=torch.float32),
            "TimeLimit.truncated": trunc_info,
            "q_team": torch.as_tensor(q[:, self._team_np], dtype=torch.float32),
            "f2": torch.as_tensor(q.sum(axis=1), dtype=torch.float32)[:, None].expand(B, N),
            "detected_sighting": torch.as_tensor(sighted, dtype=torch.float32)[:, None].expand(B, N),
        }
        for key, name in zip(self._term_keys, REWARD_TERMS):
            info[key] = torch.as_tensor(terms[name], dtype=torch.float32)
        flag = torch.full((B, N, 1), done, dtype=torch.bool)
        never = torch.zeros((B, N, 1), dtype=torch.bool)
        # every tensor is built here with its final shape and dtype on the CPU: skip the checks
        new = TensorDict._new_unsafe
        group = {"observation": obs, "info": new(info, batch_size=(B, N)),
                 "done": flag, "terminated": never, "truncated": flag.clone()}
        if reward is not None:
            group["reward"] = torch.as_tensor(reward, dtype=torch.float32).reshape(B, N, 1)
        root = torch.full((B, 1), done, dtype=torch.bool)
        out = {GROUP: new(group, batch_size=(B, N)), "done": root,
               "terminated": torch.zeros((B, 1), dtype=torch.bool), "truncated": root.clone()}
        if self.return_state:
            out["state"] = torch.from_numpy(self._states())
        td = new(out, batch_size=(B,))
        return td if dev is None or dev == torch.device("cpu") else td.to(dev)

    def _states(self) -> np.ndarray:
        """``(B, S^2 + 4 N + 1)`` float32: the env's ``state()`` of every copy."""
        sim = self.sim
        g = sim.grid
        phi = sim.team_uncertainty()
        blocks = np.add.reduceat(np.add.reduceat(phi, self._row_starts, axis=1),
                                 self._col_starts, axis=2) / self._block_cells
        B, N = self.n_copies, self.n_agents
        pose = np.empty((B, N, 4))
        pose[..., 0] = sim.pos[..., 0] / g.width
        pose[..., 1] = sim.pos[..., 1] / g.height
        pose[..., 2] = np.cos(sim.heading)
        pose[..., 3] = np.sin(sim.heading)
        remaining = np.full((B, 1), (sim.n_steps - sim.k) / sim.n_steps)
        return np.concatenate([blocks.reshape(B, -1), pose.reshape(B, -1), remaining],
                              axis=1).astype(np.float32)
