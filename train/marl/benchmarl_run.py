"""BenchMARL training runs on csc-env (MAPPO, IPPO, ...) and their checkpoints as policies.

``train_benchmarl(BenchMARLArgs(config="configs/benchmarl_small.yaml", algo="mappo"))`` builds
the csc-env task (:mod:`csc_train.marl.benchmarl_task`), BenchMARL's algorithm, MLP model and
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
:class:`csc_train.marl.benchmarl_eval.HeldOutEvaluation` flies the live policy, as
:class:`BenchMARLPolicy`, through the mission runner (:func:`csc_env.experiment.runner.fly`) on the
world seeds ``eval.first_world_seed .. + eval.worlds - 1`` (below ``2**31``: never trained on)
with the run's env config, and rewrites ``<experiment folder>/evaluations.csv`` (one row per
evaluation; the columns of :data:`csc_train.marl.benchmarl_eval.EVAL_COLUMNS`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional

from pydantic import Field, ValidationError

from csc_env.config import ConfigError, FrozenModel, format_validation_error, read_yaml_file
from csc_env.config.presets import resolve_config
from csc_env.extras import require
from csc_train.config import HeldOutWorlds

__all__ = ["BenchMARLArgs", "BenchMARLRunConfig", "load_benchmarl_config", "train_benchmarl",
           "ALGORITHMS"]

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

    path = resolve_config(path)
    raw = read_yaml_file(path) or {}
    try:
        rc = BenchMARLRunConfig.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {format_validation_error(exc, BenchMARLRunConfig, 'BenchMARL run config')}") from None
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

    from csc_train.marl.benchmarl_task import make_task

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
        from csc_train.marl.benchmarl_eval import HeldOutEvaluation

        callbacks.append(HeldOutEvaluation(rc.eval.world_seeds))
    return Experiment(task=task, algorithm_config=algo_cfg, model_config=model, seed=seed,
                      config=exp, critic_model_config=dataclasses.replace(model),
                      callbacks=callbacks)


def train_benchmarl(args: BenchMARLArgs):
    """Run BenchMARL on csc-env; returns the finished ``Experiment`` (``.folder_name``)."""

    experiment = build_experiment(args)
    quiet = contextlib.redirect_stderr(io.StringIO()) if not args.progress else contextlib.nullcontext()
    with quiet:
        experiment.run()
    return experiment
