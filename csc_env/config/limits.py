"""Size checks before work: the memory a config will need, estimated before anything is allocated.

A config that cannot fit (a 10^6 x 10^6 grid, ten million UAVs) must stop at once with one line
naming the fields that drive the size and the estimate, never as numpy's ``_ArrayMemoryError``
deep inside a step or as a silent minute of Python loops over agents. :func:`estimate_memory`
is a closed form of the validated config (a few multiplications: it runs at every config load
and env construction); :func:`check_size` compares it with the limit and raises a one-line
:class:`~csc_env.config.ConfigError`.

What is counted, per mission copy (``B`` copies in a batch, ``P`` processes each holding its own
batch; ``nx x ny`` cells, ``N`` UAVs, ``M`` maps = 1 for a shared fused map, ``N`` for per-agent
maps; worked out from :mod:`csc_env.core.simulation`, :mod:`csc_env.core.world` and
:mod:`csc_env.envs.observation`):

* grid: ``nx ny (BYTES_PER_CELL + 16 M + PER_AGENT_MAP_BYTES [M = N] N) B P`` bytes: the prior
  and its mixture temporaries, target ids, prior log-odds and uncertainty, cell owners, the
  observation views (:data:`BYTES_PER_CELL`); log-odds and uncertainty of every map (16 bytes a
  cell); with per-agent maps, each agent's increments and the fusion temporaries;
* agents: ``N BYTES_PER_AGENT B P`` (positions, headings, counters, controller state);
* communication graph (``fusion.comm_range_m`` set): ``N^2 BYTES_PER_PAIR B P`` (distances,
  adjacency, consensus weights of the largest team, bounded by ``N``);
* observations (the env, training): ``N (4 D OBS_BUFFERS + BYTES_PER_AGENT_SPACES)`` with
  ``D = 4 K^2 + G^2 + 6`` floats (window ``env.obs_window = K``, coarse ``env.obs_coarse = G``):
  the observation arrays and each agent's own space objects;
* recordings: GIF frames ``nx ny 4`` each, recorded paths ``(steps + 1) N 16`` bytes.

The limit (:func:`memory_limit`): :data:`MEMORY_FRACTION` of the machine's available memory
(``MemAvailable`` of ``/proc/meminfo``, else ``os.sysconf``), or the environment variable
``CSC_MEMORY_LIMIT`` (bytes, or with a suffix: ``512M``, ``2G``) when set. Two documented caps
hold whatever the memory: at most :data:`MAX_AGENTS` UAVs in one mission and
:data:`MAX_CELLS` grid cells (past them the per-step work, not the memory, is what never ends;
the paper flies 54 UAVs over 200 x 200 cells).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Mapping, Optional

from csc_env.config.errors import ConfigError

__all__ = ["MAX_AGENTS", "MAX_CELLS", "MEMORY_FRACTION", "MEMORY_LIMIT_ENV", "SizeEstimate",
           "estimate_memory", "check_size", "memory_limit", "available_memory", "format_bytes",
           "observation_size", "env_observation_size", "OBS_TEAMMATE"]

#: UAVs in one mission, at most (the paper: 54; the NSGA-II bounds of configs/paper.yaml: 80).
MAX_AGENTS = 10_000
#: Grid cells, at most (5000 x 5000; the paper's grid is 200 x 200).
MAX_CELLS = 25_000_000
#: Share of the available memory a command may plan to use.
MEMORY_FRACTION = 0.8
#: Environment variable that sets the memory limit instead (``2G``, ``512M``, bytes).
MEMORY_LIMIT_ENV = "CSC_MEMORY_LIMIT"

BYTES_PER_CELL = 96          # fixed per cell and copy (see the module docstring)
BYTES_PER_MAP_CELL = 16      # log-odds + uncertainty, float64
PER_AGENT_MAP_BYTES = 56     # per agent and cell with per-agent maps: increments + fusion temporaries
BYTES_PER_AGENT = 512        # per agent and copy: state, counters, controller arrays
BYTES_PER_PAIR = 33          # per agent pair with a communication range
OBS_BUFFERS = 5              # float32 observation arrays per agent (out, builder, space bounds, ...)
BYTES_PER_AGENT_SPACES = 4096  # each agent's own space objects and names (Python objects)
# the observation layout of csc_env.envs.observation (kept equal by tests/test_disk_faults.py)
OBS_WINDOW_CHANNELS = 4
OBS_STATE = 6
OBS_TEAMMATE = 6  # floats per teammate slot (env.obs_teammates)

_SUFFIX = {"": 1, "B": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def format_bytes(n: float) -> str:
    """``7.28 TiB``-style size."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} EiB"  # pragma: no cover


def available_memory() -> Optional[int]:
    """Bytes the machine can still give (``MemAvailable``), or ``None`` if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def memory_limit() -> tuple[Optional[int], str]:
    """``(bytes, description)`` of the limit a config's estimate is held to (``None``: none known).

    Raises:
        ConfigError: ``CSC_MEMORY_LIMIT`` is set to something that is not a size.
    """
    raw = os.environ.get(MEMORY_LIMIT_ENV, "").strip()
    if raw:
        text = raw.upper().removesuffix("IB").removesuffix("B")
        num, unit = (text[:-1], text[-1]) if text and text[-1] in _SUFFIX else (text, "")
        try:
            val = float(num) * _SUFFIX[unit]
        except ValueError:
            raise ConfigError(f"{MEMORY_LIMIT_ENV}={raw!r}: expected a size such as 2G, 512M or "
                              f"a number of bytes") from None
        if not val > 0:
            raise ConfigError(f"{MEMORY_LIMIT_ENV}={raw!r}: must be > 0")
        return int(val), f"the {format_bytes(val)} limit of {MEMORY_LIMIT_ENV}"
    avail = available_memory()
    if avail is None:
        return None, "no known limit"
    lim = int(avail * MEMORY_FRACTION)
    return lim, (f"the {format_bytes(lim)} a command may use ({MEMORY_FRACTION:.0%} of the "
                 f"{format_bytes(avail)} available)")


def observation_size(cfg) -> int:
    """Floats in one agent's flat observation of ``cfg`` (:func:`env_observation_size`)."""
    return env_observation_size(cfg.env)


def env_observation_size(env) -> int:
    """Floats in one agent's flat observation for an env section (or a mapping of its
    observation fields): ``4 K^2 + G^2 + 6``, plus 1 with ``obs_last_turn`` and ``6 n`` with
    ``obs_teammates = n``, and ``K^2`` with ``obs_evidence`` (a mapping without it: off)."""
    get = env.__getitem__ if isinstance(env, Mapping) else (lambda key: getattr(env, key))
    k, g = int(get("obs_window")), int(get("obs_coarse"))
    evidence = env.get("obs_evidence", False) if isinstance(env, Mapping) else env.obs_evidence
    return (OBS_WINDOW_CHANNELS * k * k + g * g + OBS_STATE + int(bool(get("obs_last_turn")))
            + OBS_TEAMMATE * int(get("obs_teammates")) + k * k * int(bool(evidence)))


@dataclass(frozen=True)
class SizeEstimate:
    """Estimated bytes by part (``grid``, ``agents``, ``comm_graph``, ``observations``, ...)."""

    parts: dict = field(default_factory=dict)
    cells: int = 0
    agents: int = 0
    maps: int = 1
    copies: int = 1

    @property
    def total(self) -> int:
        return int(sum(self.parts.values()))


def _grid_text(cfg) -> str:
    r = cfg.region
    return (f"{r.nx} x {r.ny} cells from region.width_m / region.cell_dx_m = {r.width_m:g} / "
            f"{r.cell_dx_m:g} and region.height_m / region.cell_dy_m = {r.height_m:g} / {r.cell_dy_m:g}")


def _shared_maps(cfg) -> bool:
    return cfg.fusion.comm_range_m is None and cfg.fusion.mode in ("consensus", "sum")


def estimate_memory(cfg, *, copies: int = 1, processes: int = 1, agents: Optional[int] = None,
                    observations: bool = False, frames: int = 0,
                    record_paths: bool = False) -> SizeEstimate:
    """The bytes a run of ``cfg`` needs (see the module docstring for every term).

    Args:
        cfg: a validated :class:`~csc_env.config.CSCConfig`.
        copies: missions in one batch of the core (``--batch``, a VecEnv's copies).
        processes: processes that each hold such a batch (``--workers``).
        agents: UAVs per mission if not the config's own design (the optimizer's upper bound).
        observations: the env's observation arrays and spaces are built.
        frames: uncertainty maps kept for an animation (``csc simulate --gif``).
        record_paths: every agent's path is kept.
    """
    cells = int(cfg.region.nx) * int(cfg.region.ny)
    n = int(cfg.n_agents if agents is None else agents)
    shared = _shared_maps(cfg)
    maps = 1 if shared else n
    b = int(copies) * int(processes)
    per_cell = BYTES_PER_CELL + BYTES_PER_MAP_CELL * maps + (0 if shared else PER_AGENT_MAP_BYTES * n)
    parts = {"grid": cells * per_cell * b, "agents": n * BYTES_PER_AGENT * b}
    if cfg.fusion.comm_range_m is not None and cfg.fusion.mode != "none":
        parts["comm_graph"] = n * n * BYTES_PER_PAIR * b
    if observations:
        parts["observations"] = n * (4 * observation_size(cfg) * OBS_BUFFERS * b + BYTES_PER_AGENT_SPACES)
    if frames:
        parts["frames"] = int(frames) * cells * 4
    if record_paths:
        parts["paths"] = (int(cfg.mission.n_steps) + 1) * n * 16 * b
    return SizeEstimate(parts=parts, cells=cells, agents=n, maps=maps, copies=b)


def _drivers(cfg, est: SizeEstimate, flags: dict) -> str:
    """The fields behind the biggest part of ``est``, as one phrase."""
    big = max(est.parts, key=est.parts.get)
    team = f"{est.agents} UAVs (mission.design.team_sizes = {list(cfg.mission.design.team_sizes)})"
    copies = "".join(f" x {v} {k}" for k, v in flags.items() if v and v > 1)
    if big == "grid":
        maps = ("1 shared map" if est.maps == 1 else
                f"{est.maps} maps, one per UAV (fusion.mode = {cfg.fusion.mode}, fusion.comm_range_m = "
                f"{cfg.fusion.comm_range_m}; {team})")
        return f"{_grid_text(cfg)}, {maps}{copies}"
    if big == "comm_graph":
        return f"{team} squared (fusion.comm_range_m = {cfg.fusion.comm_range_m}){copies}"
    if big == "observations":
        return (f"{team} x {observation_size(cfg)} observation floats (env.obs_window = "
                f"{cfg.env.obs_window}, env.obs_coarse = {cfg.env.obs_coarse}){copies}")
    if big == "frames":
        return f"{flags.get('frames', 0)} animation frames of {_grid_text(cfg)} (--gif-every)"
    if big == "paths":
        return f"{team} x {cfg.mission.n_steps} steps of recorded paths"
    return f"{team}{copies}"


def check_size(cfg, *, what: str = "the mission", copies: int = 1, processes: int = 1,
               agents: Optional[int] = None, observations: bool = False, frames: int = 0,
               record_paths: bool = False, copies_name: str = "copies",
               processes_name: str = "workers") -> SizeEstimate:
    """Refuse ``cfg`` (one line) when its size passes :data:`MAX_AGENTS`, :data:`MAX_CELLS` or the
    memory limit; return the estimate otherwise. Arguments as in :func:`estimate_memory`.

    Raises:
        ConfigError: ``"<what> needs about <size> of memory (<the fields behind it>), more than
            <the limit>"`` or the cap that is passed, naming the fields.
    """
    est = estimate_memory(cfg, copies=copies, processes=processes, agents=agents,
                          observations=observations, frames=frames, record_paths=record_paths)
    if est.agents > MAX_AGENTS:
        raise ConfigError(f"mission.design.team_sizes: {est.agents} UAVs in one mission "
                          f"({list(cfg.mission.design.team_sizes)}"
                          + (", the optimizer's bounds.team_size x 4" if agents is not None else "")
                          + f"), more than the limit of {MAX_AGENTS} (csc_env.config.limits.MAX_AGENTS; "
                            f"{what} would need about {format_bytes(est.total)})")
    limit, text = memory_limit()
    if limit is not None and est.total > limit:
        flags = {copies_name: copies, processes_name: processes, "frames": frames}
        raise ConfigError(f"{what} needs about {format_bytes(est.total)} of memory "
                          f"({_drivers(cfg, est, flags)}), more than {text}")
    if est.cells > MAX_CELLS:
        raise ConfigError(f"region: {_grid_text(cfg)} ({est.cells:.3g} cells), more than the limit of "
                          f"{MAX_CELLS} (csc_env.config.limits.MAX_CELLS; {what} would need about "
                          f"{format_bytes(est.total)}); make the cells larger or the region smaller")
    return est
