"""Region, grid, prior map and hidden targets (docs/model.md §1-2).

Arrays are shaped ``(ny, nx)`` and indexed ``[iy, ix]``, origin bottom-left, y up; the centre of
cell ``(iy, ix)`` is ``((ix + 0.5) dx, (iy + 0.5) dy)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from csc_env.config import ConfigError, CSCConfig
from csc_env.config.arrays import ArrayOrPath, load_prior, load_targets

__all__ = ["Grid", "World", "gaussian_mixture", "load_prior", "load_targets", "make_world",
           "prior_from_mixture"]



@dataclass(frozen=True)
class Grid:
    """The gridded region ``O``: ``nx x ny`` cells of ``dx x dy`` metres."""

    nx: int
    ny: int
    dx: float
    dy: float

    @classmethod
    def from_config(cls, cfg: CSCConfig) -> "Grid":
        r = cfg.region
        return cls(nx=r.nx, ny=r.ny, dx=float(r.cell_dx_m), dy=float(r.cell_dy_m))

    @property
    def width(self) -> float:
        return self.nx * self.dx

    @property
    def height(self) -> float:
        return self.ny * self.dy

    @property
    def cell_area(self) -> float:
        """``delta = dx * dy`` (m^2), eq. 9."""
        return self.dx * self.dy

    @property
    def xs(self) -> np.ndarray:
        """Cell-centre x coordinates ``(nx,)``."""
        return (np.arange(self.nx) + 0.5) * self.dx

    @property
    def ys(self) -> np.ndarray:
        """Cell-centre y coordinates ``(ny,)``."""
        return (np.arange(self.ny) + 0.5) * self.dy


def gaussian_mixture(grid: Grid, centres: np.ndarray, sigmas: np.ndarray) -> np.ndarray:
    """Equal-weight mixture of isotropic 2-D Gaussian densities on the cell centres.

    ``g(mu_c) = (1/n) sum_k exp(-||mu_c - c_k||^2 / (2 sigma_k^2)) / (2 pi sigma_k^2)``.

    Args:
        centres: ``(n, 2)`` bump centres (m).
        sigmas: ``(n,)`` standard deviations (m).

    Returns:
        ``(ny, nx)`` mixture density.
    """
    xs, ys = grid.xs, grid.ys
    g = np.zeros((grid.ny, grid.nx))
    for (cx, cy), s in zip(centres, sigmas):
        gx = np.exp(-((xs - cx) ** 2) / (2 * s * s))
        gy = np.exp(-((ys - cy) ** 2) / (2 * s * s))
        g += np.outer(gy, gx) / (2 * np.pi * s * s)
    return g / len(sigmas)


def prior_from_mixture(g: np.ndarray, p_floor: float, p_peak: float) -> np.ndarray:
    """``P0 = p_floor + (p_peak - p_floor) * g / max(g)`` (docs/model.md §2)."""
    return p_floor + (p_peak - p_floor) * g / g.max()


@dataclass(frozen=True)
class World:
    """One random world: the prior map ``P0`` and the hidden target cells.

    Attributes:
        grid: the region's grid.
        prior: ``(ny, nx)`` prior probability of a target per cell, in (0, 1).
        targets: ``(n_targets, 2)`` int array of target cells ``[iy, ix]``, distinct.
        seed: the world seed it was drawn from (``None`` if user-supplied).
    """

    grid: Grid
    prior: np.ndarray
    targets: np.ndarray
    seed: Optional[int] = None

    @property
    def target_mask(self) -> np.ndarray:
        """``theta``: ``(ny, nx)`` bool, True on target cells."""
        m = np.zeros((self.grid.ny, self.grid.nx), dtype=bool)
        if len(self.targets):
            m[self.targets[:, 0], self.targets[:, 1]] = True
        return m

    @property
    def n_targets(self) -> int:
        return int(len(self.targets))

    @classmethod
    def from_arrays(cls, grid: Grid, prior: ArrayOrPath, targets: ArrayOrPath,
                    seed: Optional[int] = None) -> "World":
        """A world from a user-supplied prior map and target cells (arrays or ``.npy`` paths).

        ``targets`` is either a bool ``(ny, nx)`` mask or an ``(n, 2)`` int array of ``[iy, ix]``.
        """
        p = load_prior(prior, grid, "prior")
        t = load_targets(targets, grid, "targets")
        return cls(grid=grid, prior=p, targets=t, seed=seed)


def _draw_cells(rng: np.random.Generator, weights: np.ndarray, n: int) -> np.ndarray:
    flat = weights.ravel()
    idx = rng.choice(flat.size, size=n, replace=False, p=flat / flat.sum())
    idx.sort()
    ny, nx = weights.shape
    return np.stack([idx // nx, idx % nx], axis=1).astype(np.int64)


def make_world(cfg: CSCConfig, seed: Optional[int] = None) -> World:
    """Draw a world from the config (or load the user-supplied prior / targets).

    The world seed (``cfg.world_seed`` unless ``seed`` is given) fixes the bump centres and
    widths and the target cells; targets are drawn without replacement with probability
    proportional to the mixture ``g`` (not to ``P0``). With a user prior and no user targets,
    targets are drawn proportional to the user prior.
    """
    grid = Grid.from_config(cfg)
    seed = cfg.world_seed if seed is None else int(seed)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EA2C4]))
    pc = cfg.prior
    if pc.prior_path is not None:
        prior = load_prior(pc.prior_path, grid, "prior.prior_path")  # checked before targets are drawn
        weights = prior
    else:
        n = pc.n_bumps
        centres = rng.uniform([0.0, 0.0], [grid.width, grid.height], size=(n, 2))
        sigmas = rng.uniform(pc.sigma_min_m, pc.sigma_max_m, size=n)
        weights = gaussian_mixture(grid, centres, sigmas)
        prior = prior_from_mixture(weights, pc.p_floor, pc.p_peak)
    if pc.targets_path is not None:
        targets: ArrayOrPath = pc.targets_path
    else:
        if pc.n_targets > grid.nx * grid.ny:
            raise ConfigError(f"prior.n_targets ({pc.n_targets}) exceeds the {grid.nx * grid.ny} cells")
        targets = _draw_cells(rng, np.clip(weights, 0, None) + 0.0, pc.n_targets)
    return World.from_arrays(grid, prior, targets, seed=seed)
