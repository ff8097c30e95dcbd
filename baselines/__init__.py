"""Controllers for csc-env: the paper's gradient controller, scripted baselines, learned policies.

``make_policy(spec, cfg)`` builds one from a name: ``gradient`` (the paper's controller, solver
from ``cfg.controller``), ``gradient-exact``, ``gradient-iter``, ``lawnmower``, ``random``,
``greedy`` (expected-information-gain planner), or ``ppo:PATH`` (a stable-baselines3 PPO
checkpoint).
"""

from __future__ import annotations

from .base import Policy
from .gradient import GradientPolicy

__all__ = ["Policy", "GradientPolicy", "make_policy", "POLICY_NAMES"]

POLICY_NAMES = ("gradient", "gradient-exact", "gradient-iter", "lawnmower", "random", "greedy",
                "ppo:PATH")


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
    if name == "greedy":
        from .greedy import GreedyPolicy

        return GreedyPolicy()
    if name == "random":
        from .random_policy import RandomPolicy

        return RandomPolicy()
    if name == "ppo":
        if not arg:
            raise ValueError("policy 'ppo' needs a checkpoint path: ppo:runs/<name>/best.zip")
        from train.sb3_policy import SB3Policy

        return SB3Policy.load(arg, cfg)
    raise ValueError(f"unknown policy {spec!r}; choose from {', '.join(POLICY_NAMES)}")
