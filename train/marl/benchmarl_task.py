"""csc-env as BenchMARL tasks: ``CSCTask.SMALL`` (``configs/small.yaml``) and ``CSCTask.PAPER``.

A BenchMARL task is a :class:`benchmarl.environments.TaskClass` (how to build the TorchRL env
and read its specs) named by a member of a :class:`benchmarl.environments.Task` enum. Here the
env is the project's batched :class:`csc_train.marl.torchrl_env.CSCTorchRLEnv` (BenchMARL's
``num_envs`` copies as one core batch, like VMAS), one agent group ``uav``, the global
``state`` for centralised critics (MAPPO, MASAC, MADDPG, QMIX), continuous or discrete turn
rates. The task config is a plain dict (pickled into BenchMARL's ``config.pkl``):

* ``env``: the env config as a nested dict (``CSCConfig.model_dump()``), so a checkpoint is
  self-contained;
* ``n_discrete_actions``: used when an algorithm needs discrete actions (QMIX, VDN, IQL).

Build one with :func:`make_task`; BenchMARL's ``Task.get_from_yaml`` is not used (its YAML
files live inside BenchMARL's package).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Optional

from csc_env.extras import require

require("marl", what="BenchMARL tasks")

from pathlib import Path

from benchmarl.environments.common import Task, TaskClass  # noqa: E402
from tensordict import TensorDictBase  # noqa: E402
from torchrl.data import Composite  # noqa: E402
from torchrl.envs import EnvBase  # noqa: E402

from csc_env.config import ConfigError, config_to_dict, load_config

__all__ = ["CSCTask", "CSCTaskClass", "make_task", "TASK_CONFIGS"]

#: task name -> env config shipped in configs/
TASK_CONFIGS = {"small": "small.yaml", "paper": "paper.yaml"}


class CSCTaskClass(TaskClass):
    """How BenchMARL builds and reads the csc-env TorchRL env (see the module docstring)."""

    def _cfg(self, continuous_actions: bool = True):
        cfg = load_config(self.config["env"])
        if not continuous_actions:
            cfg = cfg.replace(**{"env.action_mode": "discrete",
                                 "env.n_discrete_actions": int(self.config.get("n_discrete_actions", 5))})
        return cfg

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: Optional[int],
                    device) -> Callable[[], EnvBase]:
        cfg = self._cfg(continuous_actions)

        def make() -> EnvBase:
            from csc_train.marl.torchrl_env import CSCTorchRLEnv

            return CSCTorchRLEnv(cfg, n_copies=num_envs, seed=seed, device=device)

        return make

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(env.sim.n_steps)

    def group_map(self, env: EnvBase) -> Dict[str, List[str]]:
        return {"uav": list(env.agents)}

    def _only(self, env: EnvBase, keep: str) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        group = spec["uav"]
        for key in list(group.keys()):
            if key != keep:
                del group[key]
        del spec["state"]
        return spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._only(env, "observation")

    def info_spec(self, env: EnvBase) -> Optional[Composite]:
        return self._only(env, "info")

    def state_spec(self, env: EnvBase) -> Optional[Composite]:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Optional[Composite]:
        return None

    @staticmethod
    def env_name() -> str:
        return "csc"

    @staticmethod
    def log_info(batch: TensorDictBase) -> Dict[str, float]:
        """The mission's ``f2`` and sightings at the episodes' ends, as ``csc/f2`` etc."""
        done = batch.get(("next", "done"))[..., 0]
        if not bool(done.any()):
            return {}
        info = batch.get(("next", "uav", "info"))
        return {"csc/f2": float(info["f2"][..., 0][done].mean()),
                "csc/detected_sighting": float(info["detected_sighting"][..., 0][done].mean())}


class CSCTask(Task):
    """The csc-env tasks: ``SMALL`` and ``PAPER`` (the env configs of :data:`TASK_CONFIGS`)."""

    SMALL = None
    PAPER = None

    @staticmethod
    def associated_class():
        return CSCTaskClass


def make_task(name: str = "small", env_config: Any = None,
              env_overrides: Optional[dict] = None, n_discrete_actions: int = 5) -> CSCTaskClass:
    """A csc-env BenchMARL task.

    Args:
        name: ``small`` or ``paper`` (the task's name in BenchMARL's logs and folders).
        env_config: env config (path, dict or ``CSCConfig``); default the task's own YAML.
        env_overrides: dotted overrides of it.
        n_discrete_actions: turn rates of the discrete action space (odd).
    """


    key = str(name).lower()
    if key not in TASK_CONFIGS:
        raise ConfigError(f"task must be one of {sorted(TASK_CONFIGS)}, got {name!r}")
    if env_config is None:
        env_config = Path(__file__).resolve().parents[1] / "configs" / TASK_CONFIGS[key]
    cfg = load_config(env_config, overrides=env_overrides)
    if cfg.env.obs_mode != "flat":
        raise ConfigError("env.obs_mode must be 'flat' for BenchMARL's MLP models, "
                          f"got {cfg.env.obs_mode!r}")
    return CSCTask[key.upper()].get_task(config={"env": config_to_dict(cfg),
                                                 "n_discrete_actions": int(n_discrete_actions)})
