"""The standard user path: SuperSuit over the PettingZoo env, for stable-baselines3.

``pettingzoo_env_to_vec_env_v1(csc_env.parallel_env(cfg))`` makes one gymnasium vector env of
the ``N`` UAVs of one mission; ``concat_vec_envs_v1(..., B, base_class="stable_baselines3")``
concatenates ``B`` clones of it (stepped one after another in Python). Two defects of the
released SuperSuit (``../shared/ECOSYSTEM.md``) are worked around by :class:`SuperSuitSeeding`:

1. SB3 calls ``env.seed(s)``, which SuperSuit's wrapper lacks, and its ``reset`` drops the seed:
   the wrapper keeps the seed and passes it to the next ``reset``;
2. unseeded, the ``B`` cloudpickled clones replay the same worlds (SuperSuit issue 89): the
   wrapper always resets with a seed, so clone ``i`` of a wrapper seeded ``s`` runs the env's
   stream ``s * B + i`` (distinct clones, and distinct between runs of different seeds).

Resume: unlike :class:`csc_train.sb3.vec_env.CSCVecEnv`, this path cannot continue the world stream
of a resumed run (the clones' episode counters are out of reach); ``csc train`` prints a note
when such a run starts or resumes, and a resumed leg replays the stream from its start.

The env sets ``TimeLimit.truncated`` on its fixed horizon (SuperSuit passes infos through), and
the wrapper adds ``infos[e]["episode"]`` (return, length, ``f2``, detections) like
:class:`csc_train.sb3.vec_env.CSCVecEnv`, so ``csc_train.sb3.ppo`` logs the same scalars through either path.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
from pettingzoo.utils import BaseParallelWrapper
from stable_baselines3.common.vec_env import VecEnvWrapper

import csc_env
from csc_env.config import load_config

__all__ = ["make_supersuit_vec_env", "SuperSuitSeeding"]


class SuperSuitSeeding(VecEnvWrapper):
    """SB3 ``VecEnv`` over SuperSuit's concatenated clones with working seeds and episode stats.

    Args:
        venv: ``concat_vec_envs_v1(..., base_class="stable_baselines3")`` output.
        n_copies: number of concatenated clones ``B``.
        n_agents: UAVs per clone ``N``.
        seed: stream seed (``None``: fresh entropy).
    """

    def __init__(self, venv, n_copies: int, n_agents: int, seed: Optional[int] = None):
        super().__init__(venv)
        self.n_copies, self.n_agents = int(n_copies), int(n_agents)
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self.seed(seed)

    @property
    def stream_seed(self) -> int:
        return self._stream_seed

    #: A resumed run cannot continue the world stream: the episode counters live inside the
    #: cloudpickled clones, and SuperSuit offers no way to set them. ``csc train`` says so.
    resumes_stream = False

    @property
    def _next_episode(self) -> None:  # csc_train.sb3.ppo records None: no resumable position
        return None

    def seed(self, seed: Optional[int] = None) -> list:
        """Seed clone ``i`` with env stream ``seed * B + i`` at the next reset."""
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (2**32))
        if int(seed) < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        self._stream_seed = int(seed)
        return [self._stream_seed] * self.num_envs

    def clone_streams(self) -> list[int]:
        """The env stream seed of every clone after the next reset."""
        return [self._stream_seed * self.n_copies + i for i in range(self.n_copies)]

    def reset(self):
        self._returns[:] = 0.0
        self._lengths[:] = 0
        # ConcatVecEnv resets clone i with seed + i
        obs, self.reset_infos = self.venv.venv.reset(seed=self._stream_seed * self.n_copies)
        return obs

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        dones = np.asarray(dones, dtype=bool)
        self._returns += rew
        self._lengths += 1
        if dones.any():
            for e in np.flatnonzero(dones):
                info = infos[e]
                m = info  # the env's infos carry f2 and detected_sighting at every step
                info["episode"] = {"r": float(self._returns[e]),
                                   "l": int(self._lengths[e]),
                                   "f2": float(m["f2"]) if "f2" in m else float("nan"),
                                   "detections": int(m.get("detected_sighting", -1)),
                                   "copy": int(e // self.n_agents), "agent": int(e % self.n_agents)}
                self._returns[e] = 0.0
                self._lengths[e] = 0
        return obs, rew, dones, infos

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * self.num_envs

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        if attr_name == "render_mode":
            return [None] * self.num_envs
        return self.venv.get_attr(attr_name, indices)


class _FinalInfosKept(BaseParallelWrapper):
    """The env with empty reset infos: SuperSuit merges reset infos over the final step's on
    auto-reset, which would replace the final ``f2`` and sightings by the new episode's zeros."""

    def reset(self, seed=None, options=None):
        obs, _ = self.env.reset(seed=seed, options=options)
        return obs, {a: {} for a in obs}


def make_supersuit_vec_env(config: Any, n_copies: int = 8, seed: Optional[int] = None,
                           overrides: Optional[dict] = None) -> SuperSuitSeeding:
    """``B`` SuperSuit clones of the PettingZoo env as one SB3 ``VecEnv`` of ``B * N`` agents."""
    import supersuit as ss


    cfg = load_config(config, overrides=overrides)
    par = csc_env.parallel_env(cfg)
    n_agents = len(par.possible_agents)
    venv = ss.pettingzoo_env_to_vec_env_v1(_FinalInfosKept(par))
    venv = ss.concat_vec_envs_v1(venv, int(n_copies), num_cpus=0, base_class="stable_baselines3")
    return SuperSuitSeeding(venv, n_copies, n_agents, seed=seed)
