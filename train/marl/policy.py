"""A BenchMARL checkpoint (or a live experiment) as a csc-env policy: :class:`BenchMARLPolicy`,
which the mission runner flies like any scripted controller (``benchmarl:PATH``)."""

from __future__ import annotations

import contextlib
import io
import pickle
import tempfile
from pathlib import Path
from typing import Optional

import numpy as np

from csc_env.config import ConfigError, load_config
from csc_env.config.limits import env_observation_size
from csc_env.envs.settings import (ObservationSettings, observation_fields, observation_record,
                                   with_observation)
from csc_env.extras import require
from csc_env.policy import Policy, SimView, check_observations

__all__ = ["BenchMARLPolicy", "latest_checkpoint"]


def latest_checkpoint(path: "str | Path") -> Path:
    """``path`` if a ``.pt`` file, else the newest ``checkpoints/checkpoint_<frames>.pt`` under it."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise ConfigError(f"BenchMARL checkpoint not found: {path}")
    found = sorted(path.rglob("checkpoints/checkpoint_*.pt"),
                   key=lambda p: (p.stat().st_mtime, int(p.stem.split("_")[-1])))
    if not found:
        raise ConfigError(f"no BenchMARL checkpoint (checkpoints/checkpoint_*.pt) under {path}")
    return found[-1]


class BenchMARLPolicy(Policy):
    """The actor of a BenchMARL checkpoint, shared by the UAVs, acting deterministically.

    Each UAV acts on its own observation (decentralised execution; MAPPO's centralised critic
    is only for training). The turn rate is the actor's mean action clipped to ``[-1, 1]``
    times ``psi_dot_max`` (eq. 10), or the evenly spaced rate of a discrete action.

    Args:
        policy: the experiment's ``policy`` (a TensorDict module reading
            ``("uav", "observation")``, writing ``("uav", "action")``).
        n_agents: the group size the actor was built for (BenchMARL's networks take exactly
            that many agents); a mission with another number of UAVs (``csc optimize`` varies
            the team sizes) is flown in chunks of ``n_agents`` UAVs, which is exact for a
            decentralised actor with shared parameters (each UAV's action depends on its own
            observation only).
        shared: whether the actor's parameters are shared by the agents.
        env_settings: the observation fields the policy was trained with (``obs_window``,
            ``obs_coarse``; ``obs_last_turn`` and ``obs_teammates`` off when absent).
        discrete: ``n`` turn rates if the actions are discrete, else ``None``.
        name: label in tables.
    """

    uses_observations = True

    def __init__(self, policy, env_settings: dict, discrete: Optional[int] = None,
                 name: str = "benchmarl", n_agents: Optional[int] = None,
                 shared: bool = True, speed_max: Optional[float] = None):
        self.policy = policy
        self.n_agents = n_agents  # UAVs of the group the actor was built for
        self.shared = shared      # one set of parameters for every agent
        self.observation = observation_record(env_settings)
        self.discrete = discrete
        self.name = name
        self.speed_max = speed_max  # v normalisation of the training config (None: the flown one's)

        self.obs_size = env_observation_size(observation_fields(self.observation))

    def observation_settings(self, cfg) -> ObservationSettings:
        """The observations the policy was trained on (window sizes and speed normalisation),
        for missions of ``cfg``."""
        speed_max = cfg.bounds.speed_m_s[1] if self.speed_max is None else self.speed_max
        env = with_observation(cfg.env, self.observation)
        return ObservationSettings(env=env, speed_max=float(speed_max))

    @classmethod
    def load(cls, path: "str | Path", cfg=None, name: Optional[str] = None) -> "BenchMARLPolicy":
        """Load a BenchMARL checkpoint (``.pt``, or a run folder: its newest checkpoint).

        The experiment is rebuilt with BenchMARL's ``Experiment.reload_from_file`` into a
        temporary folder (the run folder is not written), and only its policy is kept.

        Raises:
            ConfigError: no checkpoint, or the extra is missing.
        """
        require("marl", what="benchmarl: policies")

        from benchmarl.experiment import Experiment

        ckpt = latest_checkpoint(path)
        if not (ckpt.parent.parent / "config.pkl").is_file():
            raise ConfigError(f"{ckpt}: not a BenchMARL checkpoint (no ../config.pkl)")
        with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
            exp = Experiment.reload_from_file(str(ckpt), experiment_patch={
                "save_folder": tmp, "loggers": [], "create_json": False, "evaluation": False,
                "evaluation_episodes": 1, "on_policy_n_envs_per_worker": 1,
                "off_policy_n_envs_per_worker": 1,
                "on_policy_collected_frames_per_batch": exp_frames(ckpt),
                "off_policy_collected_frames_per_batch": exp_frames(ckpt),
                "restore_map_location": "cpu"})
            pol = cls.from_experiment(exp, name=name)
            exp.close()
        pol.policy.eval()
        return pol

    @classmethod
    def from_experiment(cls, exp, name: Optional[str] = None) -> "BenchMARLPolicy":
        """The policy of a live (or reloaded) ``Experiment``: its ``policy`` module itself, not a
        copy, with the observation settings, action type and group size of its task."""
        env_cfg = exp.task.config["env"]["env"]
        speed_max = float(exp.task.config["env"]["bounds"]["speed_m_s"][1])
        discrete = None if exp.continuous_actions else int(exp.task.config["n_discrete_actions"])
        # the policy builds its own observations (observation_settings), whatever cfg.env says
        return cls(exp.policy, env_cfg, discrete=discrete,
                   name=name or f"benchmarl:{exp.algorithm_name}",
                   n_agents=len(exp.group_map["uav"]),
                   shared=bool(exp.config.share_policy_params), speed_max=speed_max)

    def act(self, sim: SimView, obs: Optional[np.ndarray] = None) -> np.ndarray:
        """Turn rates ``(B, N)`` (rad/s) from observations ``(B, N, D)``."""
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        B, N = check_observations(self.name, sim, obs, self.obs_size)
        x = torch.as_tensor(obs, dtype=torch.float32)
        n = self.n_agents or N
        if N != n:
            if not self.shared:
                raise ConfigError(f"{self.name}: the actor has one network per agent for {n} "
                                  f"UAVs; it cannot fly {N}")
            flat = x.reshape(B * N, -1)
            rows = -(-(B * N) // n) * n  # pad to whole groups of n UAVs
            x = torch.cat([flat, flat.new_zeros(rows - B * N, flat.shape[1])]).reshape(-1, n, flat.shape[1])
        td = TensorDict({"uav": TensorDict({"observation": x}, batch_size=x.shape[:2])},
                        batch_size=x.shape[:1])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            a = self.policy(td).get(("uav", "action")).cpu().numpy()
        if N != n:
            a = a.reshape(-1, *a.shape[2:])[:B * N].reshape(B, N, *a.shape[2:])
        psi = float(sim.cfg.uav.turn_rate_max_rad_s)
        if self.discrete:
            idx = (a.argmax(-1) if a.ndim == 3 and a.shape[-1] == self.discrete else a).reshape(B, N)
            return np.linspace(-psi, psi, self.discrete)[idx.astype(np.int64)]
        return np.clip(a.reshape(B, N).astype(np.float64), -1.0, 1.0) * psi


def exp_frames(ckpt: Path) -> int:
    """Frames per batch that fit one copy of the checkpoint's env (for a cheap reload)."""

    with open(ckpt.parent.parent / "config.pkl", "rb") as f:
        pickle.load(f)  # the task; its config comes second
        task_config = pickle.load(f)

    return int(load_config(task_config["env"]).mission.n_steps)
