"""The behaviour-cloning run config (``configs/bc_small.yaml``, ``csc train --config ...``): its
schema and loader, which need no torch, so a ``bc_*.yaml`` validates with the base install."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Literal, Mapping, Optional

from pydantic import Field, model_validator

from csc_env.config import ConfigError, load_config
from csc_env.policy import make_policy
from csc_train.config import (HeldOutWorlds, RunConfigFile, check_add_inputs, load_train_config,
                               validated_config)

__all__ = ["BCConfig", "BCEval", "load_bc_config", "check_chunk_teacher", "STUDENT_SEEDED"]

#: the teacher spec of expert iteration: the team planner seeded by the student being trained
STUDENT_SEEDED = "planner-seeded:student"


class BCEval(HeldOutWorlds):
    """The student's evaluation after every round (the learning curve), on held-out worlds
    ``first_world_seed .. first_world_seed + worlds - 1`` (below ``2**31``: never trained on)."""

    config: Optional[str] = Field(None, description="env config flown (default: the first data "
                                                    "config), relative to the YAML file")


class BCConfig(RunConfigFile):
    """A behaviour-cloning run (``configs/bc_small.yaml``): the fields of :class:`BCArgs`.

    Paths (``train_config``, ``data_configs``, ``eval.config``) are relative to the YAML file or
    name a shipped preset.
    """

    algo: Literal["bc"] = Field("bc", description="names the trainer: csc train --config alone")
    train_config: str = Field("ppo_small.yaml", description="PPO training config: network and "
                                                            "observation")
    env_overrides: Dict[str, Any] = Field(default_factory=dict)
    data_configs: List[str] = Field(default_factory=list)
    keep_fraction: List[float] = Field(default_factory=list)
    teacher: str = Field("greedy", description="policy spec of the teacher; "
                         f"{STUDENT_SEEDED!r}: the team planner seeded by the student itself "
                         "(expert iteration; needs init)")
    init: Optional[str] = Field(None, description="a PPO zip the student starts from (a path, "
                                "or a shipped checkpoint name): its network and observation; "
                                "every round, the first included, is then flown by the student")
    widen_actions: Optional[int] = Field(None, ge=3, le=101, description=(
        "the init's discrete head widened to this many evenly spaced turn rates before the "
        "first round (its own among them: 5 -> 9), flying as before until fitted; needs init"))
    widen_layers: Optional[List[int]] = Field(None, min_length=1, description=(
        "the init's hidden layers widened to these widths before the first round (trunk, then "
        "actor and critic: [256, 256] for [128, 128]), the new units read with weight 0 so it "
        "flies as before until fitted; needs init"))
    add_inputs: Dict[str, Any] = Field(default_factory=dict, description=(
        "observation parts the init checkpoint lacks (obs_last_turn: true, obs_teammates: n, "
        "obs_evidence: true), appended to its input with zero weights before the first round "
        "(train/sb3/widen.py), so it flies as before until fitted; needs init"))
    episodes: int = Field(64, ge=1)
    dagger_rounds: int = Field(2, ge=0, le=1000)
    dagger_episodes: Optional[int] = Field(None, ge=1)
    copies: int = Field(16, ge=1, le=4096)
    epochs: int = Field(8, ge=1, le=10_000)
    batch_size: int = Field(512, ge=1)
    learning_rate: float = Field(1e-3, gt=0, le=1)
    seed: int = Field(1, ge=0)
    torch_threads: int = Field(1, ge=1, le=64)
    chunk: int = Field(1, ge=1, le=64, description="action chunking: the student predicts the "
                       "teacher's next `chunk` planned turn rates and flies the temporal ensemble "
                       "of its predictions (1: its next action only); > 1 needs discrete actions "
                       "and a teacher that keeps a plan (planner)")
    eval: BCEval = Field(default_factory=BCEval)

    def init_path(self) -> Optional[Path]:
        """The starting checkpoint's file (``init`` as a path, else a shipped one by name)."""
        return None if self.init is None else self.checkpoint_path(self.init)

    @model_validator(mode="after")
    def _inputs(self) -> "BCConfig":
        check_add_inputs(self.add_inputs)
        return self

    @model_validator(mode="after")
    def _keep(self) -> "BCConfig":
        n = len(self.data_configs) or 1
        if self.keep_fraction and (len(self.keep_fraction) != n
                                   or not all(0.0 < k <= 1.0 for k in self.keep_fraction)):
            raise ValueError(f"keep_fraction must hold one value in (0, 1] per data config "
                             f"({n}), got {self.keep_fraction}")
        return self


def check_chunk_teacher(chunk: int, teacher, spec: str, field: str) -> None:
    """A one-line :class:`ConfigError` (``field: ...``) if ``chunk > 1`` and ``teacher`` (the
    policy of spec ``spec``) keeps no plan (``planned_turn_rates``) to label action chunks with."""
    if chunk > 1 and not hasattr(teacher, "planned_turn_rates"):
        raise ConfigError(f"{field}: {chunk} needs a teacher that keeps a plan (planner); "
                          f"{spec!r} gives its next action only")


def load_bc_config(source: "str | Path | Mapping[str, Any]",
                   overrides: Optional[Mapping[str, Any]] = None) -> BCConfig:
    """Load and validate a behaviour-cloning config (YAML path or mapping), then the configs it
    names.

    Raises:
        ConfigError: unknown key, bad value (naming the field), missing file, bad teacher, or an
            invalid training / data / evaluation config.
    """
    bc = validated_config(BCConfig, source, overrides, "bc config")
    tc = load_train_config(bc.path(bc.train_config))
    env_cfg = tc.with_env_overrides(bc.env_overrides).load_env_config()  # a bad override fails here
    if bc.chunk > 1 and env_cfg.env.action_mode != "discrete":
        raise ConfigError(f"bc config: chunk: {bc.chunk} needs env.action_mode: discrete "
                          f"(the training config gives {env_cfg.env.action_mode!r})")
    for i, c in enumerate(bc.data_configs):
        try:
            load_config(bc.path(c))
        except ConfigError as exc:
            raise ConfigError(f"bc config: data_configs[{i}]: {exc}") from None
    if bc.init is not None:
        bc.check_checkpoint(bc.init, "bc config: init")
    else:
        for key in ("widen_actions", "widen_layers", "add_inputs"):
            if getattr(bc, key):
                raise ConfigError(f"bc config: {key} widens the checkpoint the student starts "
                                  "from, which needs init")
    if bc.teacher == STUDENT_SEEDED:
        if bc.init is None:
            raise ConfigError(f"bc config: teacher: {STUDENT_SEEDED} seeds the planner with the "
                              "student, which needs init (the checkpoint it starts from)")
    else:
        try:
            teacher = make_policy(bc.teacher, load_config(bc.path(bc.data_configs[0]))
                                  if bc.data_configs else tc.load_env_config())
        except ConfigError as exc:
            raise ConfigError(f"bc config: teacher: {exc}") from None
        check_chunk_teacher(bc.chunk, teacher, bc.teacher, "bc config: chunk")
    if bc.eval.config is not None:
        load_config(bc.path(bc.eval.config))
    return bc
