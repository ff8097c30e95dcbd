"""Configuration: the typed schema of every model number, loading and validation, the shipped
presets, user-supplied arrays and the paper's constants.

    from csc_env.config import load_config
    cfg = load_config("paper", overrides={"sensor.p_detect": 0.95})

Modules: :mod:`~csc_env.config.schema` (the sections and :func:`load_config`),
:mod:`~csc_env.config.errors` (:class:`ConfigError` and the one message format),
:mod:`~csc_env.config.presets` (shipped YAMLs by name), :mod:`~csc_env.config.arrays` (user
prior / target files), :mod:`~csc_env.config.paper` (Table 4 and the paper's reported numbers).
"""

from csc_env.config.errors import ConfigError, format_validation_error
from csc_env.config.schema import (
                                   Bool,
                                   ControllerConfig,
                                   CSCConfig,
                                   DesignBounds,
                                   DesignConfig,
                                   EnvConfig,
                                   Float,
                                   FrozenModel,
                                   FusionConfig,
                                   Int,
                                   MissionConfig,
                                   OptimizerConfig,
                                   PriorConfig,
                                   RegionConfig,
                                   RewardConfig,
                                   SensorConfig,
                                   UAVConfig,
                                   UncertaintyConfig,
                                   config_to_dict,
                                   load_config,
                                   merge_overrides,
                                   read_yaml_file,
                                   set_dotted,
)

__all__ = ["ConfigError", "format_validation_error", "Bool", "ControllerConfig", "CSCConfig",
           "DesignBounds", "DesignConfig", "EnvConfig", "Float", "FrozenModel", "FusionConfig", "Int",
           "MissionConfig", "OptimizerConfig", "PriorConfig", "RegionConfig", "RewardConfig",
           "SensorConfig", "UAVConfig", "UncertaintyConfig", "config_to_dict", "load_config",
           "merge_overrides", "read_yaml_file", "set_dotted"]
