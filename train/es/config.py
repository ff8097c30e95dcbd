"""The evolution-strategies run config (``configs/es_small.yaml``, ``csc train --config ...``): its
schema and loader, which need no torch, so an ``es_*.yaml`` validates with the base install."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Literal, Mapping, Optional

from pydantic import Field, model_validator

from csc_env.config import ConfigError, CSCConfig, Float, Int, load_config
from csc_train.config import HeldOutWorlds, RunConfigFile, check_add_inputs, validated_config

__all__ = ["ESConfig", "ESEval", "load_es_config", "MAX_COPIES"]

#: most missions one iteration flies as one batch (``2 * pairs * worlds``)
MAX_COPIES = 16384


class ESEval(HeldOutWorlds):
    """The centre's evaluation every ``every`` iterations (the learning curve and ``best.zip``), on
    held-out worlds ``first_world_seed .. first_world_seed + worlds - 1``."""

    worlds: Int = Field(16, ge=0, le=10_000, description="0: no evaluation")
    every: Int = Field(10, ge=1, le=1_000_000, description="iterations between evaluations")


class ESConfig(RunConfigFile):
    """An evolution-strategies run (``configs/es_small.yaml``): OpenAI-ES on the actor of a PPO
    checkpoint, the fitness of a member its mean f2 over the iteration's worlds.

    Paths (``init``, ``env_config``) are relative to the YAML file or name a shipped checkpoint /
    config preset.
    """

    algo: Literal["es"] = Field("es", description="names the trainer: csc train --config alone")
    init: str = Field(..., description="the starting policy: a PPO zip (a path, or a shipped "
                                       "checkpoint by name, e.g. bc_small)")
    env_config: str = Field("small", description="env config flown (path or preset)")
    env_overrides: Dict[str, Any] = Field(default_factory=dict)
    iterations: Int = Field(400, ge=1, le=10_000_000)
    pairs: Int = Field(16, ge=1, le=4096, description="antithetic pairs of members per iteration")
    worlds: Int = Field(8, ge=1, le=4096, description="training worlds per iteration, flown by "
                                                      "every member (common random numbers)")
    sigma: Float = Field(0.01, gt=0, le=10, description="perturbation scale in parameter space")
    learning_rate: Float = Field(1e-3, gt=0, le=1, description="Adam step size")
    lr_schedule: Literal["constant", "linear"] = Field(
        "constant", description="linear: learning_rate * (1 - (i - 1) / iterations) at iteration "
                                "i, down to learning_rate / iterations at the last")
    layers: Literal["all", "head", "added"] = Field(
        "all", description="all: every actor weight; head: the last two layers only; added: only "
                           "the first layer's weights of the inputs add_inputs appends")
    seed: Int = Field(0, ge=0, le=2 ** 32 - 1, description="training worlds and perturbations")
    torch_threads: Int = Field(1, ge=1, le=64)
    eval: ESEval = Field(default_factory=ESEval)
    add_inputs: Dict[str, Any] = Field(default_factory=dict, description=(
        "observation parts the init checkpoint lacks (obs_last_turn: true, obs_teammates: n, "
        "obs_evidence: true), "
        "appended to its input with zero weights before the search (train/sb3/widen.py)"))

    @model_validator(mode="after")
    def _inputs(self) -> "ESConfig":
        env = check_add_inputs(self.add_inputs)
        if self.layers == "added" and not (env.obs_last_turn or env.obs_teammates
                                           or env.obs_evidence):
            raise ValueError("layers: added searches the weights of the inputs add_inputs "
                             "appends, and add_inputs adds none")
        return self

    @model_validator(mode="after")
    def _copies(self) -> "ESConfig":
        if 2 * self.pairs * self.worlds > MAX_COPIES:
            raise ValueError(f"pairs x 2 x worlds = {2 * self.pairs * self.worlds} missions per "
                             f"iteration exceeds {MAX_COPIES} (one batch of the core)")
        return self

    def lr_at(self, iteration: int) -> float:
        """Adam's step size at ``iteration`` (1-based)."""
        if self.lr_schedule == "constant":
            return float(self.learning_rate)
        return float(self.learning_rate) * max(0.0, 1.0 - (iteration - 1) / self.iterations)

    def init_path(self) -> Path:
        """The starting checkpoint's file (``init`` as a path, else a shipped one by name)."""
        return self.checkpoint_path(self.init)

    def load_env_config(self) -> CSCConfig:
        """The env config flown, with ``env_overrides`` (dotted keys, or nested sections as
        ``--set env_overrides.mission.duration_s=10`` gives them)."""
        try:
            return load_config(self.path(self.env_config), overrides=self.env_overrides)
        except ConfigError as exc:
            raise ConfigError(f"es config: env_config: {exc}") from None


def load_es_config(source: "str | Path | Mapping[str, Any]",
                   overrides: Optional[Mapping[str, Any]] = None) -> ESConfig:
    """Load and validate an evolution-strategies config (YAML path or mapping) and the env config
    it names; the starting checkpoint must exist (its contents are checked when the run loads it).

    Raises:
        ConfigError: unknown key, bad value (naming the field), a missing starting checkpoint or
            an invalid env config.
    """
    es = validated_config(ESConfig, source, overrides, "es config")
    es.load_env_config()
    es.check_checkpoint(es.init, "es config: init")
    return es
