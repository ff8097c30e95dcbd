"""BenchMARL training runs on csc-env (MAPPO, IPPO, ...) and their checkpoints as policies.

``train_benchmarl(BenchMARLArgs(config="configs/benchmarl_small.yaml", algo="mappo"))`` builds
the csc-env task (:mod:`train.benchmarl_task`), BenchMARL's algorithm, MLP model and
``ExperimentConfig`` from the YAML, and runs ``benchmarl.experiment.Experiment``: BenchMARL's own
loop, loggers (csv / tensorboard) and checkpoints. The run folder is
``runs/<name>/<benchmarl experiment name>/`` with ``checkpoints/checkpoint_<frames>.pt`` and
``config.pkl``.

A checkpoint is a policy spec: ``benchmarl:PATH`` (a ``.pt`` file, or a run folder: its newest
checkpoint) gives :class:`BenchMARLPolicy`, which the mission runner (``csc simulate``,
``compare``, ``evaluate``, ``optimize``) flies like any other policy.

The YAML (every key validated, unknown keys rejected with the field's name)::

    env_config: small.yaml      # relative to the YAML
    env_overrides: {}
    task: small                 # small | paper: the task's name in BenchMARL's folders
    algorithm: mappo            # any of benchmarl.algorithms.algorithm_config_registry
    seed: 0
    n_envs: 8                   # batched copies for collection (one core batch)
    n_discrete_actions: 5       # for algorithms with discrete actions (QMIX, VDN, IQL)
    model: {num_cells: [64, 64], activation: tanh}
    experiment: {...}           # fields of BenchMARL's ExperimentConfig over its defaults
    algorithms: {mappo: {...}}  # fields of each algorithm's config over its defaults
    eval: {worlds: 8, first_world_seed: 10000}   # held-out learning curve (0 worlds: none)

The held-out learning curve: at each of BenchMARL's evaluations (every
``experiment.evaluation_interval`` frames, and after the first iteration) the callback
:class:`train.benchmarl_eval.HeldOutEvaluation` flies the live policy, as
:class:`BenchMARLPolicy`, through the mission runner (:func:`csc_env.experiment.fly`) on the
world seeds ``eval.first_world_seed .. + eval.worlds - 1`` (below ``2**31``: never trained on)
with the run's env config, and rewrites ``<experiment folder>/evaluations.csv`` (one row per
evaluation; the columns of :data:`train.benchmarl_eval.EVAL_COLUMNS`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np
from pydantic import Field, ValidationError

from csc_env.config import ConfigError, FrozenModel, _format_error
from csc_env.policy import ObservationSettings, Policy, SimView, check_observations
from csc_env.extras import require

from .config import HeldOutWorlds

__all__ = ["BenchMARLArgs", "BenchMARLRunConfig", "load_benchmarl_config", "train_benchmarl",
           "BenchMARLPolicy", "latest_checkpoint", "ALGORITHMS"]

#: BenchMARL's algorithms (``benchmarl.algorithms.algorithm_config_registry``)
ALGORITHMS = ("mappo", "ippo", "maddpg", "iddpg", "masac", "isac", "qmix", "vdn", "iql")


class ModelSettings(FrozenModel):
    """BenchMARL's MLP (actor, and critic where the algorithm has one)."""

    num_cells: List[int] = Field([64, 64], min_length=1)
    activation: str = Field("tanh", pattern="^(tanh|relu)$")


class HeldOutEval(HeldOutWorlds):
    """The held-out learning curve: world seeds ``first_world_seed .. + worlds - 1`` (below
    ``2**31``: never trained on), flown at each of BenchMARL's evaluations."""


class BenchMARLRunConfig(FrozenModel):
    """A BenchMARL run (see the module docstring)."""

    env_config: str = "small.yaml"
    env_overrides: Dict[str, Any] = {}
    task: str = Field("small", pattern="^(small|paper)$")
    algorithm: str = "mappo"
    seed: int = Field(0, ge=0)
    n_envs: int = Field(8, ge=1, le=4096)
    n_discrete_actions: int = Field(5, ge=3, le=101)
    model: ModelSettings = ModelSettings()
    experiment: Dict[str, Any] = {}
    algorithms: Dict[str, Dict[str, Any]] = {}
    eval: HeldOutEval = Field(default_factory=HeldOutEval)


def load_benchmarl_config(path: "str | Path") -> tuple[BenchMARLRunConfig, Path]:
    """The validated run config and the env config's resolved path."""
    from csc_env.config import read_yaml_file
    from csc_env.presets import resolve_config  # a path, or a shipped preset by name

    path = resolve_config(path)
    raw = read_yaml_file(path) or {}
    try:
        rc = BenchMARLRunConfig.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {_format_error(exc)}") from None
    if rc.algorithm not in ALGORITHMS:
        raise ConfigError(f"{path}: algorithm must be one of {', '.join(ALGORITHMS)}, "
                          f"got {rc.algorithm!r}")
    for name in rc.algorithms:
        if name not in ALGORITHMS:
            raise ConfigError(f"{path}: algorithms.{name}: unknown algorithm; "
                              f"choose from {', '.join(ALGORITHMS)}")
    env_path = (path.parent / rc.env_config).resolve()
    if not env_path.is_file():
        raise ConfigError(f"{path}: env_config: file not found: {env_path}")
    return rc, env_path


def _apply(obj: Any, values: Dict[str, Any], where: str) -> Any:
    """A dataclass config with ``values`` set, each key checked against its fields."""
    names = {f.name for f in dataclasses.fields(obj)}
    for key, value in values.items():
        if key not in names:
            raise ConfigError(f"{where}.{key}: unknown field; known: {', '.join(sorted(names))}")
        setattr(obj, key, value)
    return obj


@dataclass
class BenchMARLArgs:
    """Arguments of :func:`train_benchmarl` (``csc train --algo mappo ...``).

    Attributes:
        config: run YAML (``configs/benchmarl_small.yaml``).
        algo: BenchMARL algorithm (default: the YAML's ``algorithm``).
        seed: seed (default: the YAML's).
        max_iters: experiment iterations (default: the YAML's ``experiment.max_n_iters``).
        name: run folder name under ``runs_dir`` (default ``<algo>_<config stem>_s<seed>``).
        runs_dir: parent folder of runs.
        progress: BenchMARL's tqdm bar.
    """

    config: str = "configs/benchmarl_small.yaml"
    algo: Optional[str] = None
    seed: Optional[int] = None
    max_iters: Optional[int] = None
    name: Optional[str] = None
    runs_dir: str = "runs"
    progress: bool = True


def build_experiment(args: BenchMARLArgs):
    """The ``benchmarl.experiment.Experiment`` of a run (not yet run)."""
    require("marl", what="csc train --algo " + (args.algo or "mappo"))
    import torch
    from benchmarl.algorithms import algorithm_config_registry
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from train.benchmarl_task import make_task

    rc, env_path = load_benchmarl_config(args.config)
    algo = args.algo or rc.algorithm
    if algo not in ALGORITHMS:
        raise ConfigError(f"algo must be one of {', '.join(ALGORITHMS)}, got {algo!r}")
    seed = rc.seed if args.seed is None else int(args.seed)
    if seed < 0:
        raise ConfigError(f"seed must be >= 0, got {seed}")
    task = make_task(rc.task, env_path, rc.env_overrides, rc.n_discrete_actions)

    exp = ExperimentConfig.get_from_yaml()
    exp.loggers = ["csv"]
    exp.create_json = False
    exp.render = False
    exp.checkpoint_at_end = True
    _apply(exp, rc.experiment, "experiment")
    exp.on_policy_n_envs_per_worker = exp.off_policy_n_envs_per_worker = rc.n_envs
    if args.max_iters is not None:
        if int(args.max_iters) < 1:
            raise ConfigError(f"max_iters must be >= 1, got {args.max_iters}")
        exp.max_n_iters, exp.max_n_frames = int(args.max_iters), None
    if rc.eval.worlds and not (exp.evaluation and (exp.loggers or exp.create_json)):
        raise ConfigError("eval.worlds > 0 needs experiment.evaluation: true and a logger "
                          "(the held-out curve runs at BenchMARL's evaluations); "
                          "set eval.worlds: 0 for none")
    name = args.name or f"{algo}_{Path(args.config).stem}_s{seed}"
    run_dir = Path(args.runs_dir) / name
    run_dir.mkdir(parents=True, exist_ok=True)
    exp.save_folder = str(run_dir.resolve())

    algo_cfg = algorithm_config_registry[algo].get_from_yaml()
    _apply(algo_cfg, rc.algorithms.get(algo, {}), f"algorithms.{algo}")
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[rc.model.activation]
    model = MlpConfig(num_cells=list(rc.model.num_cells), layer_class=torch.nn.Linear,
                      activation_class=act)
    callbacks = []
    if rc.eval.worlds:
        from train.benchmarl_eval import HeldOutEvaluation

        callbacks.append(HeldOutEvaluation(rc.eval.world_seeds))
    return Experiment(task=task, algorithm_config=algo_cfg, model_config=model, seed=seed,
                      config=exp, critic_model_config=dataclasses.replace(model),
                      callbacks=callbacks)


def train_benchmarl(args: BenchMARLArgs):
    """Run BenchMARL on csc-env; returns the finished ``Experiment`` (``.folder_name``)."""
    import contextlib
    import io

    experiment = build_experiment(args)
    quiet = contextlib.redirect_stderr(io.StringIO()) if not args.progress else contextlib.nullcontext()
    with quiet:
        experiment.run()
    return experiment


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
        env_settings: the ``obs_window``/``obs_coarse`` the policy was trained with.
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
        self.observation = {k: int(env_settings[k]) for k in ("obs_window", "obs_coarse")}
        self.discrete = discrete
        self.name = name
        self.speed_max = speed_max  # v normalisation of the training config (None: the flown one's)
        from csc_env.observation import N_STATE, N_WINDOW_CHANNELS

        K, G = self.observation["obs_window"], self.observation["obs_coarse"]
        self.obs_size = N_WINDOW_CHANNELS * K * K + G * G + N_STATE

    def observation_settings(self, cfg) -> ObservationSettings:
        """The observations the policy was trained on (window sizes and speed normalisation),
        for missions of ``cfg``."""
        speed_max = cfg.bounds.speed_m_s[1] if self.speed_max is None else self.speed_max
        return ObservationSettings(env=cfg.env.model_copy(update=self.observation),
                                   speed_max=float(speed_max))

    @classmethod
    def load(cls, path: "str | Path", cfg=None, name: Optional[str] = None) -> "BenchMARLPolicy":
        """Load a BenchMARL checkpoint (``.pt``, or a run folder: its newest checkpoint).

        The experiment is rebuilt with BenchMARL's ``Experiment.reload_from_file`` into a
        temporary folder (the run folder is not written), and only its policy is kept.

        Raises:
            ConfigError: no checkpoint, or the extra is missing.
        """
        require("marl", what="benchmarl: policies")
        import contextlib
        import io
        import tempfile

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
    import pickle

    with open(ckpt.parent.parent / "config.pkl", "rb") as f:
        pickle.load(f)  # the task; its config comes second
        task_config = pickle.load(f)
    from csc_env.config import load_config

    return int(load_config(task_config["env"]).mission.n_steps)
