"""The learned policies, registered with :mod:`csc_env.policy` (entry point ``csc_env.policies``).

Nothing heavy is imported here: torch and stable-baselines3 load only when such a policy is
built, and a missing install gives one line naming the extra to install.
"""

from __future__ import annotations

from csc_env.policy import register_policy

#: The one line printed when a learned policy needs the RL extra.
RL_EXTRA_HINT = 'pip install "csc-env[rl]"'


def require_rl(what: str) -> None:
    """Raise :class:`~csc_env.extras.MissingExtraError` (one line naming the extra) when torch or
    stable-baselines3 is missing."""
    from csc_env.extras import MissingExtraError, require

    try:
        require("rl", "torch", "stable_baselines3")
    except MissingExtraError as exc:
        raise MissingExtraError(f"{what}: {exc}") from None


def _ppo(arg, cfg):
    require_rl(f"policy 'ppo:{arg}'")
    from csc_env.presets import resolve_checkpoint  # a path, or a shipped one: ppo:ppo_small

    from .sb3_policy import SB3Policy

    return SB3Policy.load(resolve_checkpoint(arg), cfg)


register_policy("ppo", _ppo, arg="PATH", help="a stable-baselines3 PPO checkpoint (csc train)")


def _benchmarl(arg, cfg):
    from csc_env.extras import require

    require("marl", what=f"policy 'benchmarl:{arg}'")
    from .benchmarl_run import BenchMARLPolicy

    return BenchMARLPolicy.load(arg, cfg)


def _rllib(arg, cfg):
    from csc_env.extras import require

    require("rllib", what=f"policy 'rllib:{arg}'")
    from .rllib_run import RLlibPolicy

    return RLlibPolicy.load(arg, cfg)


register_policy("benchmarl", _benchmarl, arg="PATH",
                help="a BenchMARL checkpoint (.pt) or run folder (csc train --algo mappo|ippo|...)")
register_policy("rllib", _rllib, arg="PATH",
                help="an RLlib checkpoint folder (csc train --algo rllib-ppo)")
