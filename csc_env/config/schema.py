"""Typed, validated configuration for csc-env.

Every number of the model (``docs/model.md``) is a field here with a default; YAML files in
``configs/`` override them. Configs are validated at load time: an unknown key, a value out of
range or of the wrong type raises :class:`ConfigError` naming the field (dotted path) and what
it accepts, before any simulation runs.

Example::

    from csc_env.config import load_config
    cfg = load_config("configs/paper.yaml", overrides={"sensor.p_detect": 0.95})
"""

from __future__ import annotations

import copy
import math
import numbers
from pathlib import Path
from typing import Any, Literal, Mapping, Optional, Tuple

import numpy as np
import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator
from typing_extensions import Annotated

from csc_env.config.arrays import load_prior, load_targets
from csc_env.config.errors import ConfigError, format_validation_error
from csc_env.config.limits import check_size
from csc_env.config.presets import resolve_config  # a path, or a shipped preset's name ("paper")

__all__ = [
    "ConfigError",
    "FrozenModel",
    "Int",
    "Float",
    "Bool",
    "CSCConfig",
    "RegionConfig",
    "PriorConfig",
    "UAVConfig",
    "SensorConfig",
    "FusionConfig",
    "UncertaintyConfig",
    "MissionConfig",
    "DesignConfig",
    "DesignBounds",
    "ControllerConfig",
    "EnvConfig",
    "RewardConfig",
    "OptimizerConfig",
    "load_config",
    "config_to_dict",
    "read_yaml_file",
]


def _strict_int(v: Any) -> Any:
    # integer fields take integers only: no ``true -> 1``, no ``2.7 -> error later``, no "3"
    if isinstance(v, (bool, np.bool_)):
        raise ValueError("must be an integer, not a boolean")
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, str):
        raise ValueError("must be an integer, not a string")
    if isinstance(v, numbers.Real):
        raise ValueError("must be an integer (no decimal point)")
    return v  # pydantic reports any other type


def _finite_float(v: Any) -> Any:
    # float fields take real numbers (a YAML integer is fine) and never NaN or infinity
    if isinstance(v, (bool, np.bool_)):
        raise ValueError("must be a number, not a boolean")
    if isinstance(v, str):
        raise ValueError("must be a number, not a string")
    if isinstance(v, numbers.Real):
        if not math.isfinite(float(v)):
            raise ValueError("must be a finite number (NaN and infinity are not allowed)")
        return float(v)
    return v


def _strict_bool(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    raise ValueError("must be true or false")


#: field types of every config section: strict integers and booleans, finite floats
Int = Annotated[int, BeforeValidator(_strict_int)]
Float = Annotated[float, BeforeValidator(_finite_float)]
Bool = Annotated[bool, BeforeValidator(_strict_bool)]


class FrozenModel(BaseModel):
    """Base of every config section: immutable, unknown keys rejected, defaults validated.

    Declare fields as :data:`Int`, :data:`Float` and :data:`Bool`: integers and booleans are
    strict (``true`` is not ``1``), floats are finite.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


class RegionConfig(FrozenModel):
    """Search region ``O`` and its grid (docs/model.md §1)."""

    width_m: Float = Field(10_000.0, gt=0, le=1e6, description="region width W (m)")
    height_m: Float = Field(10_000.0, gt=0, le=1e6, description="region height H (m)")
    cell_dx_m: Float = Field(50.0, gt=0, description="cell width dx (m)")
    cell_dy_m: Float = Field(50.0, gt=0, description="cell height dy (m)")

    @model_validator(mode="after")
    def _whole_cells(self) -> "RegionConfig":
        for side, cell, name in ((self.width_m, self.cell_dx_m, "width_m"),
                                 (self.height_m, self.cell_dy_m, "height_m")):
            n = side / cell
            if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 2:
                raise ValueError(f"{name} must be a whole number (>= 2) of cells; got {n:g} cells")
        return self

    @property
    def nx(self) -> int:
        return int(round(self.width_m / self.cell_dx_m))

    @property
    def ny(self) -> int:
        return int(round(self.height_m / self.cell_dy_m))


class PriorConfig(FrozenModel):
    """Gaussian-mixture prior and hidden targets (docs/model.md §2)."""

    n_bumps: Int = Field(5, ge=1, le=1000, description="Gaussians in the mixture")
    sigma_min_m: Float = Field(2000.0, gt=0, description="smallest bump sigma (m)")
    sigma_max_m: Float = Field(3000.0, gt=0, description="largest bump sigma (m)")
    p_floor: Float = Field(0.3, gt=0, lt=1, description="prior probability far from every bump")
    p_peak: Float = Field(0.8, gt=0, lt=1, description="prior probability at the mixture's maximum")
    n_targets: Int = Field(80, ge=0, description="hidden targets (at most one per cell)")
    prior_path: Optional[str] = Field(None, description="user prior map (.npy, shape (ny, nx), values in (0,1))")
    targets_path: Optional[str] = Field(None, description="user target cells (.npy): bool (ny, nx) mask or (n, 2) [iy, ix]")

    @model_validator(mode="after")
    def _ordered(self) -> "PriorConfig":
        if self.sigma_max_m < self.sigma_min_m:
            raise ValueError(f"sigma_max_m ({self.sigma_max_m}) must be >= sigma_min_m ({self.sigma_min_m})")
        if self.p_peak < self.p_floor:
            raise ValueError(f"p_peak ({self.p_peak}) must be >= p_floor ({self.p_floor})")
        return self


class UAVConfig(FrozenModel):
    """Kinematics and sensor geometry (docs/model.md §3-4)."""

    altitude_m: Float = Field(700.0, gt=0, le=20_000, description="flight altitude h (m)")
    fov_half_angle_rad: Float = Field(0.4, gt=0, lt=math.pi / 2, description="sensor half-angle (rad)")
    turn_rate_max_rad_s: Float = Field(0.3, gt=0, le=10, description="psi_dot_max (rad/s), eq. 10")
    boundary: Literal["reflect", "none"] = Field("reflect", description="what happens at the region's edge")

    @property
    def footprint_radius_m(self) -> float:
        """``R_s = h tan(fov_half_angle)`` (eq. 1)."""
        return self.altitude_m * math.tan(self.fov_half_angle_rad)


class SensorConfig(FrozenModel):
    """Detection and false-alarm probabilities (docs/model.md §4); requires 0 < q < p < 1."""

    p_detect: Float = Field(0.9, gt=0, lt=1, description="p = P(Z=1 | target)")
    p_false_alarm: Float = Field(0.1, gt=0, lt=1, description="q = P(Z=1 | no target)")

    @model_validator(mode="after")
    def _q_below_p(self) -> "SensorConfig":
        if not self.p_false_alarm < self.p_detect:
            raise ValueError(
                f"p_false_alarm ({self.p_false_alarm}) must be < p_detect ({self.p_detect})")
        return self


class FusionConfig(FrozenModel):
    """Map fusion over the communication graph (docs/model.md §5)."""

    mode: Literal["consensus", "sum", "none"] = Field("consensus")
    comm_range_m: Optional[Float] = Field(None, gt=0, description="R_c (m); null = unlimited")


class UncertaintyConfig(FrozenModel):
    """Uncertainty map and detection criteria (docs/model.md §6)."""

    k_phi: Float = Field(0.75, gt=0, le=100, description="gain of phi = exp(-k_phi |Q|)")
    p_detect_belief: Float = Field(0.9, gt=0.5, lt=1, description="belief criterion threshold on P")


class DesignConfig(FrozenModel):
    """One design vector x = (n_cX, n_cY, N_S1..N_S4, psi0, v) (docs/model.md §8)."""

    n_cx: Int = Field(160, ge=1, description="sub-area split column (cells)")
    n_cy: Int = Field(112, ge=1, description="sub-area split row (cells)")
    team_sizes: Tuple[Int, Int, Int, Int] = Field((16, 14, 15, 9), description="N_S1..N_S4")
    psi0_deg: Float = Field(60.2014, ge=-360, le=360, description="heading offset (deg)")
    speed_m_s: Float = Field(72.6563, gt=0, le=1000, description="speed v (m/s)")

    @model_validator(mode="after")
    def _teams(self) -> "DesignConfig":
        for i, n in enumerate(self.team_sizes):
            if n < 1:
                raise ValueError(f"team_sizes[{i}] (N_S{i + 1}) must be >= 1, got {n}")
        return self

    def as_vector(self) -> Tuple[float, ...]:
        return (self.n_cx, self.n_cy, *self.team_sizes, self.psi0_deg, self.speed_m_s)


class DesignBounds(FrozenModel):
    """Bounds of the design variables (Table 2)."""

    n_cx: Tuple[Int, Int] = (40, 160)
    n_cy: Tuple[Int, Int] = (40, 160)
    team_size: Tuple[Int, Int] = (3, 20)
    psi0_deg: Tuple[Float, Float] = (0.0, 90.0)
    speed_m_s: Tuple[Float, Float] = (40.0, 75.0)

    @model_validator(mode="after")
    def _ordered(self) -> "DesignBounds":
        for name in ("n_cx", "n_cy", "team_size", "psi0_deg", "speed_m_s"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: lower bound {lo} is above upper bound {hi}")
        if self.team_size[0] < 1:
            raise ValueError(f"team_size: lower bound must be >= 1, got {self.team_size[0]}")
        if self.speed_m_s[0] <= 0:
            raise ValueError(f"speed_m_s: lower bound must be > 0, got {self.speed_m_s[0]}")
        return self


class MissionConfig(FrozenModel):
    """Mission timing and layout (docs/model.md §3 and §8)."""

    duration_s: Float = Field(120.0, gt=0, le=1e5, description="t_f (s)")
    dt_s: Float = Field(1.0, gt=0, le=100, description="time step (s)")
    segregated: Bool = Field(True, description="four sub-areas with own teams, or one team everywhere")
    design: DesignConfig = Field(default_factory=DesignConfig)
    g1_limit: Float = Field(0.5, description="g1 = mean ratio - g1_limit <= 0 (Table 3)")
    g2_detected_fraction: Float = Field(0.6, ge=0, le=1, description="g2 = this - detected/N_T <= 0")

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.dt_s))


class ControllerConfig(FrozenModel):
    """The paper's gradient controller (docs/model.md §7)."""

    solver: Literal["exact", "gradient"] = Field("exact")
    gradient_iterations: Int = Field(50, ge=1, le=10_000)
    gradient_step: Float = Field(0.5, gt=0, lt=2, description="normalised step gamma (converges for 0 < gamma < 2)")
    # the scripted references of docs/greedy.md (policies `greedy` and `planner`)
    greedy_horizon: Int = Field(6, ge=1, le=1000, description="greedy: look-ahead steps of a candidate path")
    greedy_turns: Int = Field(5, ge=1, le=101, description="greedy: candidate turn rates (odd)")
    greedy_paths: Literal["constant", "turn-straight"] = Field("constant")
    greedy_fallback: Literal["centroid", "straight"] = Field("centroid")
    planner_turns: Int = Field(5, ge=3, le=101, description="planner: turn-rate levels of a move (odd)")
    planner_blocks: Tuple[Int, ...] = Field((8,), min_length=1, description="planner: block lengths (steps) of the moves")
    planner_sweeps: Int = Field(1, ge=1, le=100, description="planner: local-search passes per step")
    planner_first_sweeps: Int = Field(4, ge=1, le=100, description="planner: passes at the first step")
    planner_init_look: Int = Field(6, ge=0, le=1000, description="planner: look-ahead of the first plan's forward greedy (0: straight)")
    planner_horizon: Int = Field(56, ge=0, le=100_000, description="planner: steps planned ahead (0: to t_f)")
    planner_sweep_every: Int = Field(2, ge=1, le=1000, description="planner: a local search every this many steps (the plan is flown between)")
    planner_belief: Literal["map", "targets"] = Field("map", description="planner: what weighs a look's outcomes in its expectation: map (the map's own P) | targets (the world's target draw, prior.n_targets, updated by the team's looks)")
    planner_reseed: Int = Field(4, ge=0, le=100_000, description="planner-seeded:SPEC: the seed policy SPEC is flown forward again every this many steps (0: at the first step only)")

    @model_validator(mode="after")
    def _odd_turns(self) -> "ControllerConfig":
        for key in ("greedy_turns", "planner_turns"):
            if getattr(self, key) % 2 == 0:
                raise ValueError(f"{key} must be odd, got {getattr(self, key)}")
        if min(self.planner_blocks) < 1:
            raise ValueError(f"planner_blocks must be >= 1, got {list(self.planner_blocks)}")
        return self


class RewardConfig(FrozenModel):
    """Reward terms of the env (docs/model.md §10)."""

    w_uncertainty: Float = Field(1.0, ge=0, description="weight of the team's uncertainty drop")
    w_detection: Float = Field(0.0, ge=0, description="bonus per newly detected target")
    w_outside: Float = Field(0.0, ge=0, description="penalty per step outside own sub-area")
    team_credit: Float = Field(1.0, ge=0, le=1, description="1 = team reward, 0 = individual credit")
    credit: Literal["team", "difference"] = Field(
        "team", description="uncertainty term: team = the team's drop (blended by team_credit; "
                            "returns add up to f2), difference = the team's drop minus the drop "
                            "without the agent's own looks of the step")

    @model_validator(mode="after")
    def _one_credit(self) -> "RewardConfig":
        # team_credit blends the team's drop with a look-share split of it; the difference
        # reward replaces both, so a blend next to it would have no meaning
        if self.credit == "difference" and self.team_credit != 1.0:
            raise ValueError(f"team_credit = {self.team_credit:g} cannot be combined with credit: "
                             "difference (team_credit blends team credit only; leave it at 1)")
        return self


class EnvConfig(FrozenModel):
    """PettingZoo front end (docs/model.md §10)."""

    obs_window: Int = Field(21, ge=3, le=201, description="local window K (cells), odd")
    obs_coarse: Int = Field(8, ge=1, le=64, description="coarse summary G x G")
    obs_mode: Literal["flat", "dict"] = Field("flat")
    obs_last_turn: Bool = Field(False, description=(
        "append the UAV's own last turn rate (fraction of psi_dot_max; 0 before the first step)"))
    obs_teammates: Int = Field(0, ge=0, le=64, description=(
        "append the n nearest teammates, 6 floats each: present, forward and rightward offset "
        "(in half-window widths), cos and sin of the heading difference, last turn rate"))
    obs_evidence: Bool = Field(False, description=(
        "append a K x K heading-up window of the team's evidence: the looks' summed "
        "log-likelihood ratio at each cell, (Q - Q0) / s (s: a look's scale on the team map, "
        "1/N_team under consensus), in misses' worth, squashed as tanh(x / 4); 0 outside the "
        "own sub-area"))
    action_mode: Literal["continuous", "discrete"] = Field("continuous")
    n_discrete_actions: Int = Field(5, ge=3, le=101, description="odd number of turn rates")
    reward: RewardConfig = Field(default_factory=RewardConfig)

    @model_validator(mode="after")
    def _odd(self) -> "EnvConfig":
        if self.obs_window % 2 == 0:
            raise ValueError(f"obs_window must be odd, got {self.obs_window}")
        if self.n_discrete_actions % 2 == 0:
            raise ValueError(f"n_discrete_actions must be odd, got {self.n_discrete_actions}")
        return self


class OptimizerConfig(FrozenModel):
    """NSGA-II outer loop (docs/model.md §8)."""

    population: Int = Field(50, ge=4, le=100_000)
    generations: Int = Field(30, ge=1, le=100_000)
    crossover_prob: Float = Field(0.8, ge=0, le=1)
    mutation_prob: Float = Field(0.2, ge=0, le=1)
    seeds_per_individual: Int = Field(1, ge=1, le=1000, description=(
        "world list of the search, world_seed + 0 .. k-1 (common random numbers): fixed "
        "replication flies every design on all k; adaptive flies at most k (the cap)"))
    reeval_seeds: Int = Field(10, ge=1, le=10_000)
    reeval_offset: Optional[Int] = Field(None, ge=-1_000_000_000, le=1_000_000_000, description=(
        "re-evaluation worlds start at world_seed + reeval_offset (null: right after the search "
        "worlds, offset k); at least k, or negative with the re-evaluation worlds ending before "
        "world_seed, so the re-evaluation never sees a search world"))
    seed: Int = Field(1, ge=0)
    policy: str = Field("gradient", description="inner controller: gradient | lawnmower | random | ppo:PATH")
    # robust segregation (docs/optimize.md, "Robust segregation")
    replication: Literal["fixed", "adaptive"] = Field("fixed", description=(
        "fixed: every design on all seeds_per_individual worlds; adaptive: a race that adds "
        "worlds only to designs whose place on the front is still in doubt"))
    initial_worlds: Int = Field(3, ge=1, le=1000, description="adaptive: worlds every design starts on")
    worlds_step: Int = Field(2, ge=1, le=1000, description="adaptive: worlds added to a doubtful design per round")
    race_budget: Int = Field(0, ge=0, le=10_000_000, description=(
        "adaptive: most worlds the race adds per generation, given to the doubtful designs with "
        "the fewest worlds first (0: no limit)"))
    world_correction: Bool = Field(True, description=(
        "adaptive: judge each design's f2 net of how easy its worlds are (world effects estimated "
        "from every design's results on the common worlds), so designs with few worlds and "
        "designs with many are compared on one scale"))
    constraint_correction: Bool = Field(False, description=(
        "adaptive, with world_correction: judge g1 and g2 net of each common world's effect too "
        "(estimated the same way), so that a design first flown on hard worlds is not stopped "
        "as infeasible for the worlds' sake"))
    race_z: Float = Field(2.0, gt=0, le=10, description=(
        "adaptive: a paired difference (or a constraint) is clear once its mean is race_z "
        "standard errors from 0"))
    race_sd_floor: Float = Field(0.01, ge=0, le=1, description=(
        "adaptive: least per-world sd assumed for a paired f2 difference and a constraint, so "
        "that a few worlds that happen to agree do not end a race"))
    objective: Literal["mean", "quantile", "mean_minus_se"] = Field("mean", description=(
        "f2 over a design's worlds: mean; quantile (the objective_quantile lower quantile: "
        "reached on at least 1 - q of the worlds); mean_minus_se (mean - objective_k sd/sqrt(n))"))
    objective_quantile: Float = Field(0.2, gt=0, lt=1)
    objective_k: Float = Field(1.0, ge=0, le=10)
    constraint: Literal["mean", "share"] = Field("mean", description=(
        "g1, g2 over a design's worlds: mean (the paper); share (met on at least "
        "constraint_share of the worlds: G is the constraint_share quantile of g)"))
    constraint_share: Float = Field(0.8, gt=0, le=1)

    @model_validator(mode="after")
    def _replication(self) -> "OptimizerConfig":
        k = self.seeds_per_individual
        if self.replication == "adaptive" and self.initial_worlds > k:
            raise ValueError(f"initial_worlds ({self.initial_worlds}) must not exceed "
                             f"seeds_per_individual ({k}), the cap of adaptive replication")
        if self.constraint_correction and not self.world_correction:
            raise ValueError("constraint_correction: true needs world_correction: true (the world "
                             "effects of f2 and of the constraints are judged together)")
        r = self.reeval_offset
        if r is not None and r < k and r + self.reeval_seeds > 0:
            raise ValueError(f"reeval_offset ({r}) must be >= seeds_per_individual ({k}), or at most "
                             f"-reeval_seeds ({-self.reeval_seeds}): the re-evaluation worlds must "
                             f"not overlap the search worlds")
        return self


class CSCConfig(FrozenModel):
    """The whole configuration of one csc-env world and mission."""

    region: RegionConfig = Field(default_factory=RegionConfig)
    prior: PriorConfig = Field(default_factory=PriorConfig)
    uav: UAVConfig = Field(default_factory=UAVConfig)
    sensor: SensorConfig = Field(default_factory=SensorConfig)
    fusion: FusionConfig = Field(default_factory=FusionConfig)
    uncertainty: UncertaintyConfig = Field(default_factory=UncertaintyConfig)
    mission: MissionConfig = Field(default_factory=MissionConfig)
    bounds: DesignBounds = Field(default_factory=DesignBounds)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    env: EnvConfig = Field(default_factory=EnvConfig)
    optimizer: OptimizerConfig = Field(default_factory=OptimizerConfig)
    world_seed: Int = Field(0, ge=0, description="seed of the prior map and the targets")
    sensor_seed: Int = Field(0, ge=0, description="seed of the sensor observations")

    @model_validator(mode="after")
    def _consistent(self) -> "CSCConfig":
        nx, ny = self.region.nx, self.region.ny
        d = self.mission.design
        if self.mission.segregated:
            if not 1 <= d.n_cx <= nx - 1:
                raise ValueError(f"mission.design.n_cx must be in [1, {nx - 1}] for a {nx}-cell-wide grid, got {d.n_cx}")
            if not 1 <= d.n_cy <= ny - 1:
                raise ValueError(f"mission.design.n_cy must be in [1, {ny - 1}] for a {ny}-cell-high grid, got {d.n_cy}")
        b = self.bounds
        if b.n_cx[1] > nx - 1 or b.n_cx[0] < 1:
            raise ValueError(f"bounds.n_cx {b.n_cx} must lie in [1, {nx - 1}]")
        if b.n_cy[1] > ny - 1 or b.n_cy[0] < 1:
            raise ValueError(f"bounds.n_cy {b.n_cy} must lie in [1, {ny - 1}]")
        if self.prior.prior_path is None and self.prior.n_targets > nx * ny:
            raise ValueError(f"prior.n_targets ({self.prior.n_targets}) exceeds the {nx * ny} cells")
        r = self.optimizer.reeval_offset
        if r is not None and self.world_seed + r < 0:
            raise ValueError(f"optimizer.reeval_offset ({r}) puts the re-evaluation worlds below 0 "
                             f"(world_seed {self.world_seed}); world seeds are >= 0")
        steps = self.mission.duration_s / self.mission.dt_s
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
            raise ValueError(f"mission.duration_s / mission.dt_s must be a whole number of steps, got {steps:g}")
        return self

    @property
    def n_agents(self) -> int:
        return int(sum(self.mission.design.team_sizes))

    def replace(self, **overrides: Any) -> "CSCConfig":
        """A copy with dotted-path overrides, validated (``cfg.replace(**{"sensor.p_detect": .95})``)."""
        return load_config(config_to_dict(self), overrides=overrides)


def read_yaml_file(path: "str | Path", what: str = "config") -> Any:
    """The parsed YAML of ``path``, or a one-line :class:`ConfigError` naming it (a folder, an
    unreadable or binary file, malformed YAML)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {path}: is a folder, not a YAML file")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {path}: not a text (YAML) file") from None
    except OSError as exc:
        raise ConfigError(f"{what} {path}: cannot read it ({exc.strerror or exc})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        first = " ".join(str(exc).split())
        raise ConfigError(f"malformed YAML in {path}: {first}") from None


def set_dotted(tree: dict, dotted: str, value: Any, what: Optional[str] = None) -> None:
    """Set ``tree[a][b]... = value`` for ``dotted = "a.b..."``, making missing sections. A mapping
    value is merged into an existing section (``{"mission": {"duration_s": 10}}`` changes that one
    field and keeps the section's others, as ``{"mission.duration_s": 10}`` does); anything else
    replaces.

    Raises:
        ConfigError: an empty part, or a part that is a value, not a section (``what`` names the
            config a ``--set`` went to; ``None``: an env config override).
    """
    parts = str(dotted).split(".")
    if not all(parts):
        raise ConfigError(f"--set {dotted}: empty part in the dotted key")
    node = tree
    for p in parts[:-1]:
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        elif not isinstance(child, dict):
            if what is None:
                raise ConfigError(f"override {dotted!r}: {p!r} is not a section")
            raise ConfigError(f"--set {dotted}: {p!r} is a value, not a section of the {what}")
        node = child
    if isinstance(value, Mapping) and isinstance(node.get(parts[-1]), dict):
        node[parts[-1]] = _deep_merge(node[parts[-1]], value)
    else:
        node[parts[-1]] = value


def merge_overrides(*layers: Optional[Mapping[str, Any]]) -> dict:
    """One override mapping that :func:`load_config` applies as it would apply ``layers`` one
    after the other (later ones win).

    A plain ``{**a, **b}`` loses a section's fields: with ``a = {"mission": {"duration_s": 10}}``
    and ``b = {"mission": {"segregated": False}}`` it keeps ``b``'s section only. Here a mapping
    whose key an earlier layer already touches (the same key, or a dotted key inside it) is
    spread into dotted leaves (``"mission.segregated"``), and every key a layer sets moves to the
    end, so it is applied after everything before it.
    """
    out: dict = {}
    for layer in layers:
        for k, v in (layer or {}).items():
            touched = any(o == k or o.startswith(k + ".") for o in out)
            items = _leaves(k, v) if isinstance(v, Mapping) and v and touched else [(k, v)]
            for kk, vv in items:
                out.pop(kk, None)
                out[kk] = vv
    return out


def _leaves(prefix: str, tree: Mapping) -> list:
    out = []
    for k, v in tree.items():
        if isinstance(v, Mapping) and v:
            out += _leaves(f"{prefix}.{k}", v)
        else:
            out.append((f"{prefix}.{k}", v))
    return out


def _deep_merge(a: dict, b: Mapping) -> dict:
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def config_to_dict(cfg: CSCConfig) -> dict:
    """Plain nested dict (YAML-serialisable) of a config."""
    return cfg.model_dump(mode="json")


def load_config(
    source: "str | Path | Mapping[str, Any] | CSCConfig | None" = None,
    overrides: Optional[Mapping[str, Any]] = None,
) -> CSCConfig:
    """Load and validate a config.

    A YAML file may start from another with ``base: other.yaml`` (path relative to the file).

    Args:
        source: a YAML path, a nested mapping, an existing :class:`CSCConfig`, or ``None`` for
            the defaults (the paper's setting).
        overrides: dotted-path values applied on top, e.g. ``{"fusion.mode": "sum"}``.

    Raises:
        ConfigError: unknown key, value out of range or of the wrong type (integers and booleans
            are strict, floats finite), malformed YAML, a missing file, a user prior/target
            ``.npy`` that is unreadable or malformed, or a mission too big for the machine's
            memory or the documented caps (:mod:`csc_env.config.limits`).
    """
    cfg = _load_config(source, overrides)
    check_size(cfg)  # one mission must fit: refused here, before anything is allocated
    return cfg


def _load_config(source, overrides) -> CSCConfig:
    """:func:`load_config` without the size check (a ``base:`` file is only a starting point)."""
    if source is None:
        tree: dict = {}
    elif isinstance(source, CSCConfig):
        tree = config_to_dict(source)
    elif isinstance(source, Mapping):

        tree = copy.deepcopy(dict(source))
    else:
        path = resolve_config(source)
        loaded = read_yaml_file(path)
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"{path}: top level must be a mapping of sections, got {type(loaded).__name__}")
        base = loaded.pop("base", None)
        if base is not None:
            # `base: other.yaml` (relative to this file): start from that config, then override
            base_path = (path.parent / str(base)) if not Path(str(base)).is_absolute() else Path(str(base))
            tree = _deep_merge(config_to_dict(_load_config(base_path, None)), loaded)
        else:
            tree = loaded
    for key, value in (overrides or {}).items():
        set_dotted(tree, key, value)
    try:
        cfg = CSCConfig.model_validate(tree)
    except ValidationError as err:
        raise ConfigError(format_validation_error(err, CSCConfig)) from None
    _check_user_arrays(cfg)
    return cfg


def _check_user_arrays(cfg: CSCConfig) -> None:
    """Load and check a user prior / target file now, so a bad one fails before any work."""
    if cfg.prior.prior_path is None and cfg.prior.targets_path is None:
        return
    if cfg.prior.prior_path is not None:
        load_prior(cfg.prior.prior_path, cfg.region, "prior.prior_path")
    if cfg.prior.targets_path is not None:
        load_targets(cfg.prior.targets_path, cfg.region, "prior.targets_path")
