"""Scripted controllers for csc-env: the paper's gradient controller and simple baselines.

They register themselves with :mod:`csc_env.policy` (module :mod:`csc_baselines.registry`, found
through the ``csc_env.policies`` entry point): ``gradient`` (the paper's controller, solver from
``cfg.controller``), ``gradient-exact``, ``gradient-iter``, ``greedy``, ``planner``, ``lawnmower``, ``random``. Learned
policies (``ppo:PATH``) register from :mod:`csc_train`. ``make_policy`` and ``POLICY_NAMES`` here are
aliases of the registry's.
"""

from __future__ import annotations

from csc_baselines.gradient import GradientPolicy
from csc_env.policy import Policy, make_policy, policy_names

__all__ = ["Policy", "GradientPolicy", "make_policy", "POLICY_NAMES"]


def __getattr__(name):
    if name == "POLICY_NAMES":  # every registered spec, scripted and learned
        return tuple(policy_names())
    raise AttributeError(f"module 'baselines' has no attribute {name!r}")
