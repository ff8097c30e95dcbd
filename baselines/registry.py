"""The scripted policies, registered with :mod:`csc_env.policy` (entry point ``csc_env.policies``).

One line per spec; the factory gets ``(arg, cfg)`` and imports its policy's module when a
policy is built, so listing the specs (``csc --help``, ``policy_names()``) loads no kernels.
"""

from __future__ import annotations

from csc_env.policy import make_policy, register_policy


def _gradient(arg, cfg):
    from csc_baselines.gradient import GradientPolicy

    return GradientPolicy.from_config(cfg)


def _gradient_exact(arg, cfg):
    from csc_baselines.gradient import GradientPolicy

    return GradientPolicy("exact")


def _gradient_iter(arg, cfg):
    from csc_baselines.gradient import GradientPolicy

    c = cfg.controller
    return GradientPolicy("gradient", c.gradient_iterations, c.gradient_step)


def _lawnmower(arg, cfg):
    from csc_baselines.lawnmower import LawnmowerPolicy

    return LawnmowerPolicy()


def _random(arg, cfg):
    from csc_baselines.random_policy import RandomPolicy

    return RandomPolicy()


def _greedy(arg, cfg):
    from csc_baselines.greedy import GreedyPolicy

    return GreedyPolicy.from_config(cfg)


def _planner(arg, cfg):
    from csc_baselines.planner import PlannerPolicy

    return PlannerPolicy.from_config(cfg)


def _planner_seeded(arg, cfg):
    from csc_baselines.planner import PlannerPolicy

    return PlannerPolicy.from_config(cfg, seed_policy=make_policy(arg, cfg))


register_policy("gradient", _gradient,
                help="the paper's Voronoi gradient controller, solver from cfg.controller")
register_policy("gradient-exact", _gradient_exact,
                help="the gradient controller with the closed-form (exact) minimiser, "
                     "whatever cfg.controller.solver says")
register_policy("gradient-iter", _gradient_iter,
                help="the gradient controller by first-order iterations "
                     "(cfg.controller.gradient_iterations / gradient_step)")
register_policy("lawnmower", _lawnmower, help="boustrophedon sweep of each agent's strip")
register_policy("random", _random, help="i.i.d. uniform turn rates, keyed per copy")
register_policy("greedy", _greedy,
                help="myopic expected-information-gain planner: each UAV picks the turn rate whose "
                     "6-step look-ahead removes the most expected uncertainty from its team's map")
register_policy("planner", _planner,
                help="receding-horizon team planner: each team improves its members' whole "
                     "remaining paths by local search on the expected uncertainty removed")
register_policy("planner-seeded", _planner_seeded, arg="SPEC",
                help="the team planner whose search starts from the policy SPEC flown forward "
                     "on an imagined copy of the mission, again every "
                     "cfg.controller.planner_reseed steps (e.g. planner-seeded:learned)")
