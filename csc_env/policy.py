"""The policy interface, the policy registry and the read-only view policies act on.

Layers import downward only: :mod:`csc_env` (core, env, mission runner, this module) knows
nothing of :mod:`baselines` or :mod:`train`. Those packages *register* their policies here, found
through the package entry-point group ``csc_env.policies`` (declared in ``pyproject.toml``): each
entry point names a module whose import calls :func:`register_policy` once per spec, e.g.
``csc_baselines.registry`` (``gradient``, ``lawnmower``, ``random``, ...) and ``csc_train.registry``
(``ppo:PATH``). Adding a policy is one line there::

    register_policy("greedy", lambda arg, cfg: GreedyPolicy(), help="one-step greedy")

A spec is ``NAME`` or ``NAME:ARG`` (``ppo:runs/x/best.zip``); :func:`make_policy` looks ``NAME``
up and calls its factory as ``factory(arg, cfg)`` (``arg`` is ``""`` when absent).

Policies never see the :class:`~csc_env.core.Simulation` itself: the mission runner hands them a
:class:`SimView`, which exposes positions, headings, maps, layout, config and team information as
read-only arrays, and has no attribute that leads to the targets.
"""

from __future__ import annotations

import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass
from importlib import metadata  # looked up at call time (tests patch metadata.entry_points)
from typing import Callable, Optional

import numpy as np

from csc_env.config import ConfigError, CSCConfig
from csc_env.envs.settings import ObservationSettings

__all__ = ["Policy", "SimView", "register_policy", "make_policy", "policy_names", "policy_help",
           "PolicyFactory", "POLICY_ENTRY_POINT_GROUP",
           "check_observations"]

#: Entry-point group whose modules register policies on import.
POLICY_ENTRY_POINT_GROUP = "csc_env.policies"

PolicyFactory = Callable[[str, CSCConfig], "Policy"]


# ----------------------------------------------------------------------------- interface
class Policy(ABC):
    """Base class of every controller.

    A policy maps the state of all copies of a batch (a :class:`SimView`) to turn rates.
    Scripted policies act on that state directly, so their missions never pay for RL
    observations; learned policies set ``uses_observations = True`` and get the env's
    observations ``(B, N, obs_dim)`` too. A policy trained with other observation settings than
    the flying config's overrides :meth:`observation_settings`.

    :meth:`reset` is called once per mission batch (after the simulation's reset) with the policy
    seed; a policy with randomness of its own must key it per copy (from the seed and the copy's
    ``world_seeds[b]`` / ``sensor_seeds[b]``), so a mission's actions do not depend on the batch.
    """

    name: str = "policy"
    uses_observations: bool = False

    def reset(self, sim: "SimView", seed: Optional[int] = None) -> None:
        """Prepare for a new mission of every copy of ``sim``."""

    @abstractmethod
    def act(self, sim: "SimView", obs: Optional[np.ndarray] = None) -> np.ndarray:
        """Turn rates ``(B, N)`` in rad/s for the next step (clipped by the core, eq. 10)."""

    def observation_settings(self, cfg: CSCConfig) -> ObservationSettings:
        """The observation settings this policy needs when flying ``cfg`` (default: ``cfg``'s)."""
        return ObservationSettings.of_config(cfg)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


def check_observations(name: str, sim, obs, obs_size: int) -> tuple[int, int]:
    """``(B, N)`` of ``sim`` after checking that a learned policy got observations
    ``(B, N, obs_size)``; a :class:`ValueError` naming the policy otherwise."""
    if obs is None:
        raise ValueError(f"{name} needs observations (uses_observations = True)")
    B, N = sim.batch, sim.n_agents
    if obs.shape != (B, N, obs_size):
        raise ValueError(f"obs: expected shape {(B, N, obs_size)}, got {obs.shape}")
    return B, N


# ----------------------------------------------------------------------------- read-only view
# The view keeps no reference to its simulation in itself (it has no instance attributes at
# all); the simulation is looked up here. Nothing on a view leads to the targets.
_BACKING: "weakref.WeakKeyDictionary[SimView, object]" = weakref.WeakKeyDictionary()


def _ro(a: np.ndarray) -> np.ndarray:
    v = np.asarray(a).view()
    v.flags.writeable = False
    return v


def _ro_copy(a: np.ndarray) -> np.ndarray:
    v = np.array(a, copy=True)
    v.flags.writeable = False
    return v


class SimView:
    """Read-only view of a :class:`~csc_env.core.Simulation` for policies, without the targets.

    Arrays are read-only (``flags.writeable = False``); small state (positions, headings) is a
    copy, maps are non-writable views of the live maps. Exposed: ``cfg``, ``batch``, ``n_agents``,
    ``n_teams``, ``n_steps``, ``k``, ``dt``, ``speed``, ``footprint_radius``, ``grid``,
    ``layout``, ``shared``, ``fusion``, the sensor model ``p``, ``q``, ``inc_hit``, ``inc_miss``,
    ``k_phi``, ``look_scale`` (each team's factor on a look's increment), ``n_maps``, ``map_of_agent``, ``team_members``, ``world_seeds``,
    ``sensor_seeds`` (to key a policy's own randomness per copy), ``pos``, ``heading``,
    ``looks``, ``reflections``, ``log_odds``, ``phi``, ``log_odds0`` and ``phi0`` (the prior),
    ``team_uncertainty()``, ``team_log_odds()``, ``voronoi_moments()``, ``voronoi_owner()``,
    ``inside_own_area()``. Not exposed: targets, sightings, sensor keys, the world object.
    """

    __slots__ = ("__weakref__",)

    def __init__(self, sim) -> None:
        _BACKING[self] = sim

    def __setattr__(self, name, value):
        raise AttributeError(f"SimView is read-only (cannot set {name!r})")

    # scalars and immutable objects
    cfg = property(lambda self: _BACKING[self].cfg)
    batch = property(lambda self: int(_BACKING[self].batch))
    n_agents = property(lambda self: int(_BACKING[self].n_agents))
    n_teams = property(lambda self: int(_BACKING[self].n_teams))
    n_steps = property(lambda self: int(_BACKING[self].n_steps))
    n_maps = property(lambda self: int(_BACKING[self].n_maps))
    k = property(lambda self: int(_BACKING[self].k))
    dt = property(lambda self: float(_BACKING[self].dt))
    speed = property(lambda self: float(_BACKING[self].speed))
    footprint_radius = property(lambda self: float(_BACKING[self].footprint_radius))
    shared = property(lambda self: bool(_BACKING[self].shared))
    fusion = property(lambda self: str(_BACKING[self].fusion))
    # the sensor model (eq. 1-6): detection / false-alarm probabilities, look increments, k_phi
    p = property(lambda self: float(_BACKING[self].p))
    q = property(lambda self: float(_BACKING[self].q))
    inc_hit = property(lambda self: float(_BACKING[self].inc_hit))
    inc_miss = property(lambda self: float(_BACKING[self].inc_miss))
    k_phi = property(lambda self: float(_BACKING[self].k_phi))
    look_scale = property(lambda self: _ro_copy(_BACKING[self].look_scale))
    grid = property(lambda self: _BACKING[self].grid)
    layout = property(lambda self: _BACKING[self].layout)
    world_seeds = property(lambda self: tuple(_BACKING[self].world_seeds))
    sensor_seeds = property(lambda self: tuple(_BACKING[self].sensor_seeds))
    # arrays
    pos = property(lambda self: _ro_copy(_BACKING[self].pos))
    heading = property(lambda self: _ro_copy(_BACKING[self].heading))
    looks = property(lambda self: _ro_copy(_BACKING[self].looks))
    reflections = property(lambda self: _ro_copy(_BACKING[self].reflections))
    map_of_agent = property(lambda self: _ro(_BACKING[self].map_of_agent))
    team_members = property(lambda self: _ro(_BACKING[self].team_members))
    log_odds = property(lambda self: _ro(_BACKING[self].log_odds))
    phi = property(lambda self: _ro(_BACKING[self].phi))
    log_odds0 = property(lambda self: _ro(_BACKING[self].log_odds0))
    phi0 = property(lambda self: _ro(_BACKING[self].phi0))

    def team_uncertainty(self) -> np.ndarray:
        """``(B, ny, nx)`` each team's uncertainty on its own domain (read-only)."""
        return _ro(_BACKING[self].team_uncertainty())

    def team_log_odds(self) -> np.ndarray:
        """``(B, ny, nx)`` each team's map on its own domain (read-only)."""
        return _ro(_BACKING[self].team_log_odds())

    def voronoi_moments(self):
        """``(mass (B, N), centroid (B, N, 2))`` of every agent's Voronoi cell (eqs. 8-9)."""
        mass, centroid = _BACKING[self].voronoi_moments()
        return _ro(mass), _ro(centroid)

    def voronoi_owner(self) -> np.ndarray:
        """``(B, ny, nx)`` the agent owning each cell (see ``Simulation.voronoi_owner``)."""
        return _ro(_BACKING[self].voronoi_owner())

    def inside_own_area(self) -> np.ndarray:
        """``(B, N)`` bool: the agent is inside its own team's domain."""
        return _ro(_BACKING[self].inside_own_area())

    def __repr__(self) -> str:
        return f"SimView(batch={self.batch}, n_agents={self.n_agents}, k={self.k})"


# ----------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class _Entry:
    factory: PolicyFactory
    help: str
    arg: Optional[str]  # metavar of the argument (e.g. "PATH"), None for none


_REGISTRY: dict[str, _Entry] = {}
_PLUGINS_LOADED = False


def register_policy(name: str, factory: PolicyFactory, *, help: str = "",
                    arg: Optional[str] = None, replace: bool = False) -> None:
    """Register policy ``name``: ``make_policy("name[:ARG]", cfg)`` returns ``factory(ARG, cfg)``.

    Args:
        name: the spec's name (no ``:``).
        factory: ``factory(arg: str, cfg: CSCConfig) -> Policy``; ``arg`` is ``""`` when absent.
            It may raise :class:`ConfigError` (e.g. a missing optional dependency, a bad path).
        help: one line for ``--help`` and error messages.
        arg: metavar of the argument the spec takes (``"PATH"``), or ``None``.
        replace: allow re-registering an existing name.
    """
    if not name or ":" in name or name != name.strip():
        raise ValueError(f"policy name must be non-empty without ':' or spaces, got {name!r}")
    if name in _REGISTRY and not replace and _REGISTRY[name].factory is not factory:
        raise ValueError(f"policy {name!r} is already registered")
    _REGISTRY[name] = _Entry(factory, help, arg)


def _load_plugins() -> None:
    """Import every module of the ``csc_env.policies`` entry-point group (once)."""
    global _PLUGINS_LOADED
    if _PLUGINS_LOADED:
        return
    _PLUGINS_LOADED = True

    for ep in sorted(metadata.entry_points(group=POLICY_ENTRY_POINT_GROUP), key=lambda e: e.name):
        ep.load()  # an import error here is a broken install: let it surface


def policy_names(with_args: bool = True) -> list[str]:
    """Registered specs, e.g. ``["gradient", ..., "ppo:PATH"]`` (``with_args``: show ``:ARG``)."""
    _load_plugins()
    return [f"{n}:{e.arg}" if (with_args and e.arg) else n for n, e in _REGISTRY.items()]


def policy_help() -> str:
    """``name: help`` of every registered policy, one per line."""
    _load_plugins()
    return "\n".join(f"{n}{':' + e.arg if e.arg else ''}: {e.help}" for n, e in _REGISTRY.items())


def make_policy(spec: str, cfg: Optional[CSCConfig] = None) -> Policy:
    """A policy from its spec ``NAME[:ARG]`` (see the module docstring).

    Raises:
        ConfigError: unknown name (the message lists the registered ones), a missing argument, or
            whatever the factory rejects.
    """
    _load_plugins()
    cfg = CSCConfig() if cfg is None else cfg
    name, _, arg = str(spec).strip().partition(":")
    entry = _REGISTRY.get(name)
    if entry is None:
        raise ConfigError(f"unknown policy {spec!r}; choose from {', '.join(policy_names())}")
    if entry.arg and not arg:
        raise ConfigError(f"policy {name!r} needs an argument: {name}:{entry.arg}")
    if not entry.arg and arg:
        raise ConfigError(f"policy {name!r} takes no argument, got {spec!r}")
    return entry.factory(arg, cfg)
