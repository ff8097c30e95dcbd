"""The learned policies, registered with :mod:`csc_env.policy` (entry point ``csc_env.policies``).

Nothing heavy is imported here: torch and stable-baselines3 load only when such a policy is
built, and a missing install gives one line naming the extra to install.
"""

from __future__ import annotations

from csc_env.config import ConfigError, load_config
from csc_env.config.presets import resolve_config
from csc_env.extras import require
from csc_env.policy import register_policy
from csc_train.shipped import resolve_checkpoint, shipped_checkpoint


def require_rl(what: str) -> None:
    """Raise :class:`~csc_env.extras.MissingExtraError` (one line naming ``what`` and the extra)
    when torch or stable-baselines3 is missing."""

    require("rl", "torch", "stable_baselines3", what=what)


def _ppo(arg, cfg):
    require_rl(f"policy 'ppo:{arg}'")
    from csc_train.sb3.policy import SB3Policy  # torch: only when a ppo: policy is built

    return SB3Policy.load(resolve_checkpoint(arg), cfg)


register_policy("ppo", _ppo, arg="PATH", help="a stable-baselines3 PPO checkpoint (csc train)")


def _benchmarl(arg, cfg):
    require("marl", what=f"policy 'benchmarl:{arg}'")
    from csc_train.marl.policy import BenchMARLPolicy  # a back end: loaded when its policy is built

    return BenchMARLPolicy.load(arg, cfg)


def _rllib(arg, cfg):
    require("rllib", what=f"policy 'rllib:{arg}'")
    from csc_train.rllib.rllib_run import RLlibPolicy  # a back end: loaded when its policy is built

    return RLlibPolicy.load(arg, cfg)


register_policy("benchmarl", _benchmarl, arg="PATH",
                help="a BenchMARL checkpoint (.pt) or run folder (csc train --algo mappo|ippo|...)")
register_policy("rllib", _rllib, arg="PATH",
                help="an RLlib checkpoint folder (csc train --algo rllib-ppo)")


#: ``learned``: the shipped learned policy of each preset (train/checkpoints/NAME.zip), the best
#: learned policy for that world, each trained by one ``csc train --config ...`` (docs/rl.md)
LEARNED = {"paper": "learned_paper", "small": "learned_small"}
#: ``learned-scratch``: the best shipped policy trained from the reward alone (no teacher data, no
#: clone weights) for each preset (docs/rl.md)
LEARNED_SCRATCH = {"paper": "scratch_paper", "small": "ppo_small"}


def _world_key(cfg) -> tuple:
    """What a learned policy is tied to: the region and its grid, and the sensor altitude (the
    footprint in cells). Team sizes, speed, heading, segregation and fusion may differ (the
    optimiser varies them)."""
    r = cfg.region
    return (float(r.width_m), float(r.height_m), float(r.cell_dx_m), float(r.cell_dy_m),
            float(cfg.uav.altitude_m))


def learned_checkpoint(cfg, spec: str = "learned") -> str:
    """The shipped checkpoint name of ``spec`` (``learned`` or ``learned-scratch``) for ``cfg``
    (``"learned_paper"`` for ``learned`` and any config whose region, grid and altitude equal
    configs/paper.yaml's).

    Raises:
        ConfigError: no shipped policy of that kind for this world; the message names the
            configs that have one.
    """
    table = {"learned": LEARNED, "learned-scratch": LEARNED_SCRATCH}[spec]
    key = _world_key(cfg)
    for preset, checkpoint in table.items():
        if _world_key(load_config(resolve_config(preset))) == key:
            return checkpoint
    w, h, dx, _, alt = key
    have = ", ".join(f"configs/{p}.yaml" for p in table)
    kind = "learned" if spec == "learned" else "from-scratch learned"
    raise ConfigError(f"policy {spec!r}: no shipped {kind} policy for this config ({w:g} x "
                      f"{h:g} m, {dx:g} m cells, altitude {alt:g} m); configs with one: {have} "
                      "(same region, grid and altitude); otherwise train one and fly ppo:PATH")


def _shipped_learned(spec: str):
    def build(arg, cfg):
        require_rl(f"policy {spec!r}")
        from csc_train.sb3.policy import SB3Policy  # torch: only when the policy is built

        return SB3Policy.load(shipped_checkpoint(learned_checkpoint(cfg, spec)), cfg, name=spec)

    return build


register_policy("learned", _shipped_learned("learned"),
                help="the shipped learned policy of the config flown (configs/paper.yaml: a greedy "
                     "clone fine-tuned by PPO, configs/ppo_ft_paper.yaml; configs/small.yaml: a "
                     "planner clone, configs/bc_small.yaml)")
register_policy("learned-scratch", _shipped_learned("learned-scratch"),
                help="the shipped policy trained from the reward alone for the config flown "
                     "(configs/paper.yaml, configs/small.yaml; docs/rl.md)")
