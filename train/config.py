"""Typed, validated config of a PPO training run (``configs/ppo_small.yaml``).

The YAML names the env config (``env_config``, a path relative to the YAML file), optional
dotted overrides of it, the size of the batched adapter, the PPO hyperparameters and the
periodic evaluation on held-out worlds. Unknown keys and out-of-range values raise
:class:`csc_env.config.schema.ConfigError` naming the field, like the env config; integer and boolean
fields are strict (``true`` is not ``1``, ``1`` is not ``true``) and floats must be finite
(the ``Int`` / ``Bool`` / ``Float`` types of :mod:`csc_env.config.schema`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional

from pydantic import Field, ValidationError, model_validator

from csc_env.config import (
    Bool,
    ConfigError,
    CSCConfig,
    EnvConfig,
    Float,
    FrozenModel,
    Int,
    format_validation_error,
    load_config,
    merge_overrides,
    read_yaml_file,
    set_dotted,
)
from csc_env.config.presets import resolve_config
from csc_env.core.simulation import STREAM_SEED_FLOOR
from csc_env.envs.settings import OPTIONAL_OBSERVATION_PARTS
from csc_train.shipped import resolve_checkpoint

__all__ = ["PPOHyper", "EvalSettings", "RunConfigFile", "FinetuneSettings", "CurriculumStage", "TrainConfig",
           "config_tree", "validated_config", "load_train_config", "Args", "check_add_inputs"]


class PPOHyper(FrozenModel):
    """Hyperparameters passed to ``stable_baselines3.PPO`` (names as in SB3)."""

    learning_rate: Float = Field(3e-4, gt=0, le=1)
    lr_schedule: str = Field("constant", pattern="^(constant|linear)$",
                             description="linear: learning_rate * (1 - timesteps / total_timesteps)")
    n_steps: Int = Field(60, ge=1, le=100_000, description="steps per env (agent) per rollout")
    batch_size: Int = Field(1920, ge=2, description="minibatch size (agent-steps)")
    n_epochs: Int = Field(5, ge=1, le=100)
    gamma: Float = Field(0.99, gt=0, le=1)
    gae_lambda: Float = Field(0.95, ge=0, le=1)
    clip_range: Float = Field(0.2, gt=0, le=1)
    ent_coef: Float = Field(0.0, ge=0, le=1)
    vf_coef: Float = Field(0.5, ge=0, le=10)
    max_grad_norm: Float = Field(0.5, gt=0, le=100)
    target_kl: Optional[Float] = Field(None, gt=0)
    normalize_advantage: Bool = True
    log_std_init: Float = Field(0.0, ge=-10, le=5, description="initial log std of the Gaussian action")
    net_arch: List[Int] = Field([64, 64], min_length=1, description="hidden layers (pi and vf)")
    activation: str = Field("tanh", pattern="^(tanh|relu)$")
    shared_trunk: Int = Field(1, ge=0, description="first hidden layers shared by actor and critic (0: none)")
    reward_scale: Float = Field(1.0, gt=0, description="rewards times this before PPO sees them")

    @model_validator(mode="after")
    def _layers(self) -> "PPOHyper":
        for i, n in enumerate(self.net_arch):
            if not 1 <= n <= 4096:
                raise ValueError(f"net_arch[{i}] must be in [1, 4096], got {n}")
        if self.shared_trunk > len(self.net_arch):
            raise ValueError(f"shared_trunk ({self.shared_trunk}) exceeds the {len(self.net_arch)} "
                             "layers of net_arch")
        return self


def check_add_inputs(add_inputs: Mapping[str, Any]) -> EnvConfig:
    """The env section that ``add_inputs`` (a run config's optional observation parts to give
    its init checkpoint, ``train/sb3/widen.py``) sets, its values validated as the env's own.

    Raises:
        ValueError: an unknown part, or a value the env section rejects (naming the field).
    """
    for key in add_inputs:
        if key not in OPTIONAL_OBSERVATION_PARTS:
            raise ValueError(f"add_inputs: unknown observation part {key!r} (one of "
                             f"{', '.join(OPTIONAL_OBSERVATION_PARTS)})")
    try:
        return EnvConfig.model_validate(dict(add_inputs))
    except ValidationError as exc:
        raise ValueError(format_validation_error(exc, EnvConfig, "add_inputs")) from None


class HeldOutWorlds(FrozenModel):
    """Evaluation worlds ``first_world_seed .. first_world_seed + worlds - 1``, all below
    ``2**31`` (training worlds come from ``episode_seeds``, all ``>= 2**31``, so none is ever
    trained on). The training-time learning curves of every trainer (ppo, bc, BenchMARL) use it."""

    worlds: Int = Field(8, ge=0, le=10_000, description="0: no evaluation")
    first_world_seed: Int = Field(10_000, ge=0)

    @model_validator(mode="after")
    def _held_out(self) -> "HeldOutWorlds":
        if self.first_world_seed + self.worlds > STREAM_SEED_FLOOR:
            raise ValueError(f"evaluation world seeds must stay below 2**31 (held out from training), "
                             f"got {self.first_world_seed}..{self.first_world_seed + self.worlds - 1}")
        return self

    @property
    def world_seeds(self) -> List[int]:
        return list(range(self.first_world_seed, self.first_world_seed + self.worlds))


class RunConfigFile(FrozenModel):
    """A run config whose paths are relative to its YAML file (``source_dir``, set by the loader)
    or name a shipped preset / checkpoint: the bc and es configs."""

    source_dir: str = Field(".", description="directory the paths are relative to (set by the "
                                             "loader)")

    def path(self, p: str) -> str:
        """``p`` relative to the YAML file when that file exists, else as given (a preset)."""
        q = Path(p)
        if q.is_absolute():
            return str(q)
        here = Path(self.source_dir) / q
        return str(here) if here.is_file() else p

    def checkpoint_path(self, p: str) -> Path:
        """The checkpoint ``p`` names: a file (relative to the YAML file or as given), else a
        shipped one by name (:func:`csc_train.shipped.resolve_checkpoint`)."""
        return resolve_checkpoint(self.path(p))

    def check_checkpoint(self, p: str, field: str) -> None:
        """A one-line :class:`ConfigError` naming ``field`` unless :meth:`checkpoint_path` of
        ``p`` is a file (its contents are checked when the run loads it)."""
        if not self.checkpoint_path(p).is_file():
            raise ConfigError(f"{field}: no checkpoint {p!r} (neither a file nor a shipped "
                              "checkpoint name)")


class EvalSettings(HeldOutWorlds):
    """Periodic evaluation during training on held-out worlds.

    World seeds ``first_world_seed .. first_world_seed + worlds - 1`` are explicit and below
    ``2**31``, so training (whose worlds come from ``episode_seeds``, all ``>= 2**31``) never
    flies them. They differ from ``csc evaluate``'s default worlds (0..29), so the model picked
    as best is reported on worlds it was not selected on.
    """

    every_steps: Int = Field(200_000, ge=1, description="agent-steps between evaluations")
    worlds: Int = Field(8, ge=1, le=10_000)


class FinetuneSettings(FrozenModel):
    """PPO started from a behaviour clone (``configs/ft_paper.yaml``; :mod:`csc_train.sb3.finetune`).

    The run's network takes the clone's weights (actor and critic); the first
    ``critic_warmup_updates`` PPO updates train the critic's own layers only (the actor and any
    trunk it shares stay as cloned), then every update adds ``kl_coef(t) * KL(clone || policy)``
    (mean over the minibatch's states) to the PPO loss, ``kl_coef(t) = kl_coef * max(0, 1 - t /
    (kl_anneal_fraction * total_timesteps))`` with ``t`` the agent-steps done.
    """

    checkpoint: str = Field(..., description="the clone's SB3 zip: a path (relative to this file) "
                                              "or a shipped checkpoint's name (learned_paper)")
    critic_warmup_updates: Int = Field(10, ge=0, le=100_000, description="critic-only PPO updates (rollouts) first")
    kl_coef: Float = Field(0.5, ge=0, le=1000, description="initial weight of KL(clone || policy)")
    kl_anneal_fraction: Float = Field(0.5, gt=0, le=1, description="fraction of total_timesteps over which kl_coef falls linearly to 0")


class CurriculumStage(FrozenModel):
    """A stage flown before the run's own env: until ``until * total_timesteps`` agent-steps the
    rollouts come from the run's env with these ``env_overrides`` added (for example fewer UAVs
    per team: ``mission.design.team_sizes``), in ``n_copies`` missions. Every stage keeps the run's
    observation and action spaces and its number of SB3 envs (``n_copies`` x UAVs), so one PPO
    model and rollout buffer serve the whole run; the held-out evaluation always flies the run's
    own env."""

    until: Float = Field(..., gt=0, lt=1, description="the stage ends at this fraction of total_timesteps")
    env_overrides: Dict[str, Any] = Field(default_factory=dict, description="dotted env overrides, "
                                                                             "on top of the run's")
    n_copies: Int = Field(..., ge=1, le=4096, description="missions stepped together in this stage")


class TrainConfig(FrozenModel):
    """One PPO training run (parameter sharing over all UAVs of all copies)."""

    env_config: str = Field("small.yaml", description="env config YAML, relative to this file")
    env_overrides: Dict[str, Any] = Field(default_factory=dict, description="dotted env overrides")
    adapter: str = Field("batched", pattern="^(batched|supersuit)$",
                         description="batched: csc_train.sb3.vec_env.CSCVecEnv; supersuit: SuperSuit path")
    n_copies: Int = Field(16, ge=1, le=4096, description="missions stepped together (B)")
    total_timesteps: Int = Field(2_000_000, ge=1, description="agent-steps (SB3 timesteps)")
    seed: Int = Field(0, ge=0)
    checkpoint_every_steps: Int = Field(500_000, ge=1)
    torch_threads: Int = Field(1, ge=1, le=64)
    deterministic_torch: Bool = Field(True, description="torch.use_deterministic_algorithms")
    ppo: PPOHyper = Field(default_factory=PPOHyper)
    eval: EvalSettings = Field(default_factory=EvalSettings)
    finetune: Optional[FinetuneSettings] = Field(None, description="start from a behaviour clone (null: from scratch)")
    curriculum: List[CurriculumStage] = Field(default_factory=list, description="stages flown "
                                              "before the run's own env, in order of until")
    source_dir: str = Field(".", description="directory env_config is relative to (set by the loader)")

    def finetune_checkpoint_path(self) -> Optional[Path]:
        """``finetune.checkpoint``: a file relative to the YAML's folder, else a shipped checkpoint
        by name (:func:`csc_train.shipped.resolve_checkpoint`); ``None`` from scratch."""
        if self.finetune is None:
            return None
        p = Path(self.finetune.checkpoint)
        here = p if p.is_absolute() else Path(self.source_dir) / p
        return here if here.is_file() else resolve_checkpoint(self.finetune.checkpoint)

    def env_config_path(self) -> Path:
        p = Path(self.env_config)
        return p if p.is_absolute() else Path(self.source_dir) / p

    @model_validator(mode="after")
    def _stages(self) -> "TrainConfig":
        ends = [s.until for s in self.curriculum]
        if any(b <= a for a, b in zip(ends, ends[1:])):
            raise ValueError(f"curriculum: the stages' until must increase, got {ends}")
        if self.curriculum and self.adapter != "batched":
            raise ValueError("curriculum needs adapter: batched")
        return self

    def with_env_overrides(self, extra: Optional[Mapping[str, Any]]) -> "TrainConfig":
        """This config with ``extra`` env overrides applied after its own (a section both give
        keeps the fields of each: :func:`csc_env.config.merge_overrides`)."""
        if not extra:
            return self
        return self.model_copy(update={"env_overrides": merge_overrides(self.env_overrides, extra)})

    def load_env_config(self) -> CSCConfig:
        """The validated env config with ``env_overrides`` applied."""
        return load_config(self.env_config_path(), overrides=self.env_overrides)

    def load_stage_config(self, k: int) -> CSCConfig:
        """Curriculum stage ``k``'s env config: the run's, with the stage's overrides on top
        (``k == len(curriculum)``: the run's own)."""
        if k == len(self.curriculum):
            return self.load_env_config()
        try:
            return load_config(self.env_config_path(),
                               overrides=merge_overrides(self.env_overrides, self.curriculum[k].env_overrides))
        except ConfigError as exc:
            raise ConfigError(f"training config: curriculum[{k}]: {exc}") from None

    def stage_ends(self) -> List[int]:
        """The agent-step at which each curriculum stage ends (the run's own env: total_timesteps)."""
        return [int(round(s.until * self.total_timesteps)) for s in self.curriculum] + [self.total_timesteps]

    def stage_at(self, timesteps: int, ends: Optional[List[int]] = None) -> int:
        """The stage whose rollouts start at ``timesteps`` (a stage ends at the first rollout end
        at or past its end); ``ends``: the run's :meth:`stage_ends` as fixed when it started."""
        ends = self.stage_ends() if ends is None else ends
        return sum(timesteps >= e for e in ends[:len(self.curriculum)])

    def stage_copies(self, k: int) -> int:
        return self.n_copies if k == len(self.curriculum) else self.curriculum[k].n_copies


def config_tree(source: "str | Path | Mapping[str, Any]", overrides: Optional[Mapping[str, Any]],
                what: str) -> dict:
    """The raw tree of a run config (a YAML path, a preset name or a mapping) with ``source_dir``
    set (relative paths in it are relative to the YAML) and the dotted ``overrides`` applied.

    Raises:
        ConfigError: an unreadable or malformed file, a top level that is not a mapping, or an
            override into a value (one line naming ``what``).
    """
    if isinstance(source, Mapping):
        tree = dict(source)
        tree.setdefault("source_dir", ".")
    else:

        path = resolve_config(source)
        tree = read_yaml_file(path, what)
        tree = {} if tree is None else tree
        if not isinstance(tree, dict):
            raise ConfigError(f"{path}: top level must be a mapping, got {type(tree).__name__}")
        if "source_dir" not in tree:
            tree["source_dir"] = str(path.parent)
    for key, value in (overrides or {}).items():
        set_dotted(tree, key, value, what)
    return tree


def validated_config(model, source: "str | Path | Mapping[str, Any]",
                     overrides: Optional[Mapping[str, Any]], what: str):
    """``model`` (a pydantic run-config class) validated from :func:`config_tree`'s tree.

    Raises:
        ConfigError: as :func:`config_tree`, or a bad field (one line naming it and ``what``).
    """
    tree = config_tree(source, overrides, what)
    try:
        return model.model_validate(tree)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err, model, what)) from None


def load_train_config(source: "str | Path | Mapping[str, Any]",
                      overrides: Optional[Mapping[str, Any]] = None) -> TrainConfig:
    """Load and validate a training config (YAML path or mapping), then its env config.

    Raises:
        ConfigError: unknown key, bad value (naming the field), missing file, or an invalid
            env config / override.
    """
    tc = validated_config(TrainConfig, source, overrides, "training config")
    env_cfg = tc.load_env_config()  # fail now, not after the first rollout
    if tc.finetune is not None:
        from csc_train.sb3.policy import check_checkpoint_file

        try:
            check_checkpoint_file(tc.finetune_checkpoint_path())
        except ConfigError as exc:
            raise ConfigError(f"training config: finetune.checkpoint: {exc}") from None
    rollout = tc.ppo.n_steps * tc.n_copies * env_cfg.n_agents
    if tc.curriculum:
        from csc_train.sb3.vec_env import make_spaces  # gymnasium: only for a curriculum

        own = make_spaces(env_cfg)
    for k, stage in enumerate(tc.curriculum):
        stage_cfg = tc.load_stage_config(k)
        spaces = make_spaces(stage_cfg)
        if spaces != own:
            raise ConfigError(f"training config: curriculum[{k}]: its observation or action space "
                              f"({spaces[0]}, {spaces[1]}) is not the run's ({own[0]}, {own[1]}); "
                              "keep env.obs_* and env.action_* as the run's")
        n_envs = stage.n_copies * stage_cfg.n_agents
        if n_envs != tc.n_copies * env_cfg.n_agents:
            raise ConfigError(
                f"training config: curriculum[{k}]: n_copies {stage.n_copies} x {stage_cfg.n_agents} UAVs "
                f"= {n_envs} SB3 envs; every stage needs the run's n_copies {tc.n_copies} x "
                f"{env_cfg.n_agents} UAVs = {tc.n_copies * env_cfg.n_agents}")
    if tc.ppo.batch_size > rollout:
        raise ConfigError(f"ppo.batch_size ({tc.ppo.batch_size}) exceeds one rollout of "
                          f"n_steps * n_copies * agents = {rollout} agent-steps")
    return tc


@dataclass
class Args:
    """Arguments of ``csc train`` (the YAML holds everything else); the CLI flags derive from
    these fields (:func:`csc_env.cli.args.add_dataclass_arguments`)."""

    config: str = field(default="configs/ppo_small.yaml", metadata={"help": "training config YAML"})
    total_steps: Optional[int] = field(default=None, metadata={
        "help": "agent-steps to train in total (default: total_timesteps of the YAML); rounded "
                "up to whole rollouts, with a note"})
    seed: Optional[int] = field(default=None, metadata={
        "help": "seed of torch, the action sampling and the training worlds (default: the YAML's)"})
    name: Optional[str] = field(default=None, metadata={
        "help": "run folder name under --runs-dir (default: ppo_<config stem>_s<seed>)"})
    resume: Optional[str] = field(default=None, metadata={
        "metavar": "RUN", "help": "run folder (or name under --runs-dir) to continue from its "
                                  "last checkpoint"})
    runs_dir: str = field(default="runs", metadata={"help": "parent folder of run folders"})
    progress: bool = field(default=True, metadata={"help": "no progress bar or notes"})
    adapter: Optional[str] = field(default=None, metadata={
        "choices": ("batched", "supersuit"),
        "help": "rollout adapter (default: the YAML's); supersuit cannot resume its world stream"})
    out: Optional[str] = field(default=None, metadata={
        "help": "run folder (default: RUNS_DIR/NAME); overrides --runs-dir/--name"})
    overrides: Optional[dict] = field(default=None, metadata={
        "help": "dotted overrides of the training config (--set)"})
    log: Optional[object] = field(default=None, metadata={"help": "callable for notes (default: print)"})


#: ``csc train --algo`` values: SB3's PPO, BenchMARL's algorithms, RLlib's multi-agent PPO,
#: behaviour cloning of a scripted teacher (train/bc), evolution strategies on f2 (train/es)
BENCHMARL_ALGOS = ("mappo", "ippo", "maddpg", "iddpg", "masac", "isac", "qmix", "vdn", "iql")
ALGOS = ("ppo",) + BENCHMARL_ALGOS + ("rllib-ppo", "bc", "es")

#: each backend's default run config
DEFAULT_CONFIGS = {"ppo": "configs/ppo_small.yaml", "rllib-ppo": "configs/rllib_small.yaml",
                   "bc": "configs/bc_small.yaml", "es": "configs/es_small.yaml",
                   **{a: "configs/benchmarl_small.yaml" for a in BENCHMARL_ALGOS}}


@dataclass
class BackendArgs:
    """The ``csc train`` flags that choose the training library (declared once, like :class:`Args`)."""

    algo: Optional[str] = field(default=None, metadata={
        "choices": ALGOS,
        "help": "ppo: SB3 parameter sharing; mappo, ippo, ...: BenchMARL (configs/benchmarl_*.yaml); "
                "rllib-ppo: RLlib on Ray (configs/rllib_*.yaml); bc: behaviour cloning + DAgger "
                "(configs/bc_*.yaml); es: evolution strategies on f2 from a checkpoint "
                "(configs/es_*.yaml). Default: the config's top-level algo key, else ppo"})
    max_iters: Optional[int] = field(default=None, metadata={
        "help": "BenchMARL / RLlib training iterations (default: the YAML's)"})
    address: Optional[str] = field(default=None, metadata={
        "help": "rllib-ppo: Ray cluster to join (ray://host:10001 or host:6379); default: start "
                "a local Ray instance"})
