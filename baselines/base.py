"""The policy interface (defined in :mod:`csc_env.policy`; re-exported here for old imports)."""

from csc_env.policy import Policy, SimView

__all__ = ["Policy", "SimView"]
