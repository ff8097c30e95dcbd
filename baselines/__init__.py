"""Controllers for csc-env: the paper's gradient controller, scripted baselines, learned policies.

``make_policy(spec, cfg)`` builds one from a name: ``gradient`` (the paper's controller, solver
from ``cfg.controller``), ``gradient-exact``, ``gradient-iter``, ``lawnmower``, ``random``, or
``ppo:PATH`` (a stable-baselines3 PPO checkpoint), ``benchmarl:PATH`` (a BenchMARL checkpoint
``.pt`` or run folder) or ``rllib:PATH`` (an RLlib checkpoint folder).
"""

from __future__ import annotations

from .base import Policy
from .gradient import GradientPolicy

__all__ = ["Policy", "GradientPolicy", "make_policy", "POLICY_NAMES"]

POLICY_NAMES = ("gradient", "gradient-exact", "gradient-iter", "lawnmower", "random", "ppo:PATH",
                "benchmarl:PATH", "rllib:PATH")


def make_policy(spec: str, cfg=None) -> Policy:
    """A policy from its name (see the module docstring)."""
    from csc_env.config import CSCConfig

    cfg = CSCConfig() if cfg is None else cfg
    name, _, arg = spec.partition(":")
    if name == "gradient":
        return GradientPolicy.from_config(cfg)
    if name == "gradient-exact":
        return GradientPolicy("exact")
    if name == "gradient-iter":
        c = cfg.controller
        return GradientPolicy("gradient", c.gradient_iterations, c.gradient_step)
    if name == "lawnmower":
        from .lawnmower import LawnmowerPolicy

        return LawnmowerPolicy()
    if name == "random":
        from .random_policy import RandomPolicy

        return RandomPolicy()
    if name == "ppo":
        if not arg:
            raise ValueError("policy 'ppo' needs a checkpoint path: ppo:runs/<name>/best.zip")
        from train.sb3_policy import SB3Policy

        return SB3Policy.load(arg, cfg)
    if name in ("benchmarl", "rllib"):
        if not arg:
            raise ValueError(f"policy {name!r} needs a checkpoint path: {name}:PATH")
        if name == "benchmarl":
            from train.benchmarl_run import BenchMARLPolicy

            return BenchMARLPolicy.load(arg, cfg)
        from train.rllib_run import RLlibPolicy

        return RLlibPolicy.load(arg, cfg)
    raise ValueError(f"unknown policy {spec!r}; choose from {', '.join(POLICY_NAMES)}")
