"""RLlib multi-agent PPO on csc-env (one policy shared by every UAV), locally or on a Ray cluster.

``train_rllib(RLlibArgs(config="configs/rllib_small.yaml"))`` starts a local Ray instance (or
joins the cluster at ``address``), builds RLlib's PPO (new API stack) over
``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv(csc_env.parallel_env(cfg))`` with
``num_env_runners`` env-runner actors, maps every agent to the one module ``"shared"``
(parameter sharing), trains ``max_iters`` iterations and saves the algorithm with
``Algorithm.save_to_path`` into ``runs/<name>/checkpoint/`` (plus ``csc_policy.json``: the env
config the policy was trained on). A Ray instance it started is shut down at the end.

The checkpoint is a policy spec: ``rllib:runs/<name>/checkpoint`` gives :class:`RLlibPolicy`
(the shared RLModule, loaded without Ray), which the mission runner flies.

The YAML (every key validated)::

    env_config: small.yaml        # relative to the YAML
    env_overrides: {}
    seed: 0
    max_iters: 20
    num_env_runners: 2
    num_envs_per_env_runner: 1
    checkpoint_every_iters: 10    # 0: only at the end
    ppo: {lr, gamma, lambda_, train_batch_size, minibatch_size, num_epochs, clip_param,
          entropy_coeff, vf_loss_coeff, fcnet_hiddens, fcnet_activation}
"""

from __future__ import annotations

import json
import shutil
import socket
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np
from pydantic import Field, ValidationError

import csc_env
from csc_env.config import (
    ConfigError,
    FrozenModel,
    config_to_dict,
    format_validation_error,
    load_config,
    read_yaml_file,
)
from csc_env.config.presets import resolve_config
from csc_env.config.limits import env_observation_size
from csc_env.envs.settings import (ObservationSettings, observation_fields, observation_record,
                                   with_observation)
from csc_env.extras import require
from csc_env.policy import Policy, SimView, check_observations
from csc_env.runs.procs import held_stderr, start_local_ray

__all__ = ["RLlibArgs", "RLlibRunConfig", "RLlibResult", "load_rllib_config", "train_rllib",
           "RLlibPolicy", "connect_ray", "ENV_NAME", "MODULE_ID"]

#: the env name registered with Ray's tune registry, and the one shared RLModule
ENV_NAME = "csc_v0"
MODULE_ID = "shared"


class PPOSettings(FrozenModel):
    """RLlib PPO settings (names as in ``PPOConfig.training`` / the default MLP)."""

    lr: float = Field(3e-4, gt=0, le=1)
    gamma: float = Field(0.99, gt=0, le=1)
    lambda_: float = Field(0.95, ge=0, le=1)
    train_batch_size: int = Field(1920, ge=2, description="agent-steps per learner update")
    minibatch_size: int = Field(480, ge=1)
    num_epochs: int = Field(4, ge=1, le=100)
    clip_param: float = Field(0.2, gt=0, le=1)
    entropy_coeff: float = Field(0.0, ge=0, le=1)
    vf_loss_coeff: float = Field(1.0, ge=0, le=10)
    fcnet_hiddens: List[int] = Field([64, 64], min_length=1)
    fcnet_activation: str = Field("tanh", pattern="^(tanh|relu)$")


class RLlibRunConfig(FrozenModel):
    """An RLlib run (see the module docstring)."""

    env_config: str = "small.yaml"
    env_overrides: Dict[str, Any] = {}
    seed: int = Field(0, ge=0)
    max_iters: int = Field(20, ge=1)
    num_env_runners: int = Field(2, ge=0, le=1024)
    num_envs_per_env_runner: int = Field(1, ge=1, le=256)
    checkpoint_every_iters: int = Field(0, ge=0)
    ppo: PPOSettings = PPOSettings()


def load_rllib_config(path: "str | Path") -> tuple[RLlibRunConfig, Any]:
    """The validated run config and the env's validated :class:`CSCConfig`."""

    path = resolve_config(path)
    raw = read_yaml_file(path) or {}
    try:
        rc = RLlibRunConfig.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {format_validation_error(exc, RLlibRunConfig, 'RLlib run config')}") from None
    env_path = (path.parent / rc.env_config).resolve()
    if not env_path.is_file():
        raise ConfigError(f"{path}: env_config: file not found: {env_path}")
    cfg = load_config(env_path, overrides=rc.env_overrides)
    if cfg.env.obs_mode != "flat":
        raise ConfigError(f"{path}: env.obs_mode must be 'flat' for RLlib's MLP, got {cfg.env.obs_mode!r}")
    return rc, cfg


@dataclass
class RLlibArgs:
    """Arguments of :func:`train_rllib` (``csc train --algo rllib-ppo ...``).

    Attributes:
        config: run YAML (``configs/rllib_small.yaml``).
        seed, max_iters, num_env_runners: override the YAML's.
        name: run folder name under ``runs_dir`` (default ``rllib_<config stem>_s<seed>``).
        runs_dir: parent folder of runs.
        address: Ray cluster to join (``host:port`` of the GCS, or ``ray://host:port``);
            ``None`` starts a local Ray instance (shut down at the end).
        connect_timeout_s: how long to wait for ``address`` to answer.
        ray_temp_dir: Ray's session folder for a local instance (default: a fresh
            ``csc-ray-*`` folder in the system temp dir, removed after the run).
    """

    config: str = "configs/rllib_small.yaml"
    seed: Optional[int] = None
    max_iters: Optional[int] = None
    num_env_runners: Optional[int] = None
    name: Optional[str] = None
    runs_dir: str = "runs"
    address: Optional[str] = None
    connect_timeout_s: float = 15.0
    ray_temp_dir: Optional[str] = None


@dataclass
class RLlibResult:
    """What a run produced."""

    run_dir: Path
    checkpoint: Path
    iterations: int
    env_steps: int
    n_env_runners: int  # healthy remote env runners of the algorithm
    history: List[Dict[str, float]]


def _env_creator(env_config: dict):
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(csc_env.parallel_env(env_config["cfg"]))


def _map_to_shared(agent_id, episode=None, **kwargs) -> str:
    return MODULE_ID


def _host_port(address: str) -> tuple[str, int]:
    rest = address.split("://", 1)[-1]
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ConfigError(f"--address must be host:port or ray://host:port, got {address!r}")
    return host, int(port)


def connect_ray(address: Optional[str], *, num_cpus: int, timeout_s: float = 15.0,
                temp_dir: Optional[str] = None) -> bool:
    """Join the Ray cluster at ``address`` or start a local instance; True if we started it.

    Raises:
        ConfigError: ``address`` unreachable within ``timeout_s`` (checked with a plain TCP
            connect first, so an unreachable address fails fast with one line).
    """
    import ray

    if ray.is_initialized():
        return False
    if address is not None:
        host, port = _host_port(address)
        try:
            with socket.create_connection((host, port), timeout=timeout_s):
                pass
        except OSError as exc:
            raise ConfigError(f"cannot reach the Ray cluster at {address} within {timeout_s:g} s "
                              f"({exc.strerror or exc}); start it with `ray start --head` or "
                              "leave out --address for a local Ray") from None
        try:
            with held_stderr():  # Ray's C++ client logs a refused token itself
                ray.init(address=address, log_to_driver=False, logging_level="warning")
        except Exception as exc:  # noqa: BLE001 - a wrong token, a refused node: ray's own types
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise ConfigError(f"--address {address}: cannot connect to Ray: {first}") from None
        return False
    start_local_ray(num_cpus, temp_dir=temp_dir)  # on 127.0.0.1 only
    return True


def build_ppo_config(rc: RLlibRunConfig, cfg, seed: int, num_env_runners: int):
    """RLlib's ``PPOConfig`` of a run: one module ``shared`` for every UAV."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, _env_creator)
    p = rc.ppo
    n_steps = int(cfg.mission.n_steps)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"cfg": config_to_dict(cfg)})
        .framework("torch")
        .env_runners(num_env_runners=num_env_runners,
                     num_envs_per_env_runner=rc.num_envs_per_env_runner,
                     rollout_fragment_length=n_steps, num_cpus_per_env_runner=1)
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=_map_to_shared)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={
            MODULE_ID: RLModuleSpec(model_config={"fcnet_hiddens": list(p.fcnet_hiddens),
                                                  "fcnet_activation": p.fcnet_activation})}))
        .training(lr=p.lr, gamma=p.gamma, lambda_=p.lambda_,
                  train_batch_size_per_learner=p.train_batch_size,
                  minibatch_size=p.minibatch_size, num_epochs=p.num_epochs,
                  clip_param=p.clip_param, entropy_coeff=p.entropy_coeff,
                  vf_loss_coeff=p.vf_loss_coeff)
        .learners(num_learners=0)
        .debugging(seed=seed, log_level="ERROR")
    )


def train_rllib(args: RLlibArgs) -> RLlibResult:
    """Train RLlib's multi-agent PPO on csc-env; see the module docstring."""
    require("rllib", what="csc train --algo rllib-ppo")
    rc, cfg = load_rllib_config(args.config)
    seed = rc.seed if args.seed is None else int(args.seed)
    iters = rc.max_iters if args.max_iters is None else int(args.max_iters)
    runners = rc.num_env_runners if args.num_env_runners is None else int(args.num_env_runners)
    if seed < 0 or iters < 1 or runners < 0:
        raise ConfigError(f"seed >= 0, max_iters >= 1 and num_env_runners >= 0 needed; got "
                          f"{seed}, {iters}, {runners}")
    name = args.name or f"rllib_{Path(args.config).stem}_s{seed}"
    run_dir = Path(args.runs_dir).resolve() / name
    run_dir.mkdir(parents=True, exist_ok=True)


    import ray

    # a local Ray's session folder: the given one, else a short-named one of our own that is
    # removed after the run (Ray leaves its session folders behind otherwise)
    own_tmp = None
    temp_dir = args.ray_temp_dir
    if args.address is None and temp_dir is None and not ray.is_initialized():
        temp_dir = own_tmp = tempfile.mkdtemp(prefix="csc-ray-")
    try:
        started = connect_ray(args.address, num_cpus=runners + 1,
                              timeout_s=args.connect_timeout_s, temp_dir=temp_dir)
    except BaseException:
        if own_tmp:
            shutil.rmtree(own_tmp, ignore_errors=True)
        raise
    try:
        algo = build_ppo_config(rc, cfg, seed, runners).build_algo()
        runners = int(algo.env_runner_group.num_healthy_remote_workers())
        history = []
        ckpt = run_dir / "checkpoint"
        env_steps = 0
        for it in range(1, iters + 1):
            res = algo.train()
            er = res.get("env_runners", {})
            env_steps = int(res.get("num_env_steps_sampled_lifetime",
                                    er.get("num_env_steps_sampled_lifetime", env_steps)))
            history.append({"iteration": it, "env_steps": env_steps,
                            "episode_return_mean": float(er.get("episode_return_mean", np.nan))})
            if rc.checkpoint_every_iters and it % rc.checkpoint_every_iters == 0 and it < iters:
                _save(algo, ckpt, cfg)
        _save(algo, ckpt, cfg)
        (run_dir / "history.json").write_text(json.dumps(history, indent=1))
        algo.stop()
    finally:
        if started:
            ray.shutdown()
        if own_tmp:
            shutil.rmtree(own_tmp, ignore_errors=True)
    return RLlibResult(run_dir=run_dir, checkpoint=ckpt, iterations=iters, env_steps=env_steps,
                       n_env_runners=runners, history=history)


def _save(algo, ckpt: Path, cfg) -> None:
    """Save into ``ckpt`` via a sibling temporary folder, so no half-written checkpoint stays."""

    tmp = ckpt.with_name(ckpt.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    algo.save_to_path(str(tmp))
    (tmp / "csc_policy.json").write_text(json.dumps({"env": config_to_dict(cfg)}, indent=1))
    old = ckpt.with_name(ckpt.name + ".old")
    if ckpt.exists():
        ckpt.rename(old)
    tmp.rename(ckpt)
    shutil.rmtree(old, ignore_errors=True)


class RLlibPolicy(Policy):
    """The shared RLModule of an RLlib checkpoint, acting deterministically for every UAV.

    The turn rate is the mean of the module's Gaussian clipped to ``[-1, 1]`` (RLlib's
    ``normalize_actions`` maps ``[-1, 1]`` onto the env's ``Box(-1, 1)`` unchanged) times
    ``psi_dot_max``; discrete actions take the most likely turn rate.

    Args:
        module: the loaded torch RLModule.
        env_cfg: the env config it was trained on (its observation and action settings).
        name: label in tables.
    """

    uses_observations = True

    def __init__(self, module, env_cfg, name: str = "rllib"):
        self.module = module
        self.observation = observation_record(env_cfg.env)
        self.discrete = (int(env_cfg.env.n_discrete_actions)
                         if env_cfg.env.action_mode == "discrete" else None)
        self.name = name
        self.speed_max = float(env_cfg.bounds.speed_m_s[1])  # v normalisation it was trained with

        self.obs_size = env_observation_size(observation_fields(self.observation))

    def observation_settings(self, cfg) -> ObservationSettings:
        """The observations the policy was trained on (window sizes and speed normalisation),
        for missions of ``cfg``."""
        env = with_observation(cfg.env, self.observation)
        return ObservationSettings(env=env, speed_max=self.speed_max)

    @classmethod
    def load(cls, path: "str | Path", cfg=None, name: Optional[str] = None) -> "RLlibPolicy":
        """Load ``runs/<name>/checkpoint`` (written by :func:`train_rllib`); Ray need not run.

        Raises:
            ConfigError: not such a checkpoint, or the extra is missing.
        """
        require("rllib", what="rllib: policies")
        from ray.rllib.core.rl_module.rl_module import RLModule

        path = Path(path)
        meta = path / "csc_policy.json"
        mod_dir = path / "learner_group" / "learner" / "rl_module" / MODULE_ID
        if not meta.is_file() or not mod_dir.is_dir():
            raise ConfigError(f"RLlib checkpoint not found: {path} (expected csc_policy.json and "
                              f"learner_group/learner/rl_module/{MODULE_ID}/)")
        env_cfg = load_config(json.loads(meta.read_text())["env"])
        module = RLModule.from_checkpoint(str(mod_dir.resolve()))  # pyarrow wants absolute paths
        module.eval()
        return cls(module, env_cfg, name=name or f"rllib:{path.parent.name}")

    def act(self, sim: SimView, obs: Optional[np.ndarray] = None) -> np.ndarray:
        """Turn rates ``(B, N)`` (rad/s) from observations ``(B, N, D)``."""
        import torch

        B, N = check_observations(self.name, sim, obs, self.obs_size)
        x = torch.as_tensor(obs.reshape(B * N, -1), dtype=torch.float32)
        with torch.no_grad():
            out = self.module.forward_inference({"obs": x})
        logits = out["action_dist_inputs"].cpu().numpy()
        psi = float(sim.cfg.uav.turn_rate_max_rad_s)
        if self.discrete:
            return np.linspace(-psi, psi, self.discrete)[logits.argmax(-1)].reshape(B, N)
        mean = logits[:, : logits.shape[1] // 2]  # (mean, log_std) of the diagonal Gaussian
        return (np.clip(mean.reshape(B, N), -1.0, 1.0) * psi)
