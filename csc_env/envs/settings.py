"""What fixes a policy's observations (window sizes, speed normalisation): a light leaf module, so
the policy interface can name it without loading the observation kernels."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from csc_env.config import CSCConfig

__all__ = ["ObservationSettings", "OBSERVATION_DEFAULTS", "OPTIONAL_OBSERVATION_PARTS",
           "observation_fields", "observation_record", "with_observation"]

#: The env fields that fix a policy's observation (and so its network's input size), with the
#: values a record that lacks one means: the window sizes have no such default (a record
#: without them flies the flying config's), the optional parts are off.
OBSERVATION_DEFAULTS = {"obs_window": None, "obs_coarse": None, "obs_last_turn": False,
                        "obs_teammates": 0, "obs_evidence": False}
#: the optional parts: appended after the others, so a trained network can be given them
OPTIONAL_OBSERVATION_PARTS = tuple(k for k, v in OBSERVATION_DEFAULTS.items() if v is not None)


def observation_fields(record) -> dict:
    """Every observation field of ``record`` (an env section, or a mapping such as a
    checkpoint's ``csc_observation``), typed; an optional part a mapping lacks is off."""
    get = record.get if isinstance(record, Mapping) else (lambda k, d: getattr(record, k))
    out = {}
    for k, default in OBSERVATION_DEFAULTS.items():
        v = get(k, default)
        if v is None:
            raise KeyError(k)
        out[k] = bool(v) if isinstance(default, bool) else int(v)
    return out


def with_observation(env_cfg, record):
    """``env_cfg`` (an env section) with every observation field of ``record``: the env a
    policy trained with that record flies, whatever ``env_cfg`` says of an optional part the
    record lacks (off)."""
    return env_cfg.model_copy(update=observation_fields(record))


def observation_record(record) -> dict:
    """What a checkpoint records of ``record``'s observation fields: the window sizes, and the
    optional parts only when on (so records of policies without them keep their old form)."""
    return {k: v for k, v in observation_fields(record).items()
            if OBSERVATION_DEFAULTS[k] is None or v != OBSERVATION_DEFAULTS[k]}


@dataclass(frozen=True)
class ObservationSettings:
    """What fixes a learned policy's observation: window sizes and normalisation constants.

    Attributes:
        env: the env section (``obs_window``, ``obs_coarse``) the observations are built with.
        speed_max: the speed that normalises ``v`` in the state vector (m/s).
    """

    env: object
    speed_max: float

    @classmethod
    def of_config(cls, cfg: CSCConfig) -> "ObservationSettings":
        """The settings a config gives its env: its ``env`` section and ``bounds.speed_m_s[1]``."""
        return cls(env=cfg.env, speed_max=float(cfg.bounds.speed_m_s[1]))
