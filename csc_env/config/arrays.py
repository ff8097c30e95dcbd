"""User-supplied arrays of a config: the prior map and the target cells (``.npy`` files or arrays),
loaded and checked against the grid so a bad one fails at load time with one line naming it."""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, Union

import numpy as np

from csc_env.config.errors import ConfigError

__all__ = ["load_prior", "load_targets", "ArrayOrPath", "GridShape"]

ArrayOrPath = Union[np.ndarray, str, Path]


class GridShape(Protocol):
    """Anything with the grid's cell counts: the core's ``Grid`` or the config's ``region``."""

    nx: int
    ny: int


def load_prior(a: ArrayOrPath, grid: GridShape, what: str = "prior") -> np.ndarray:
    """A user prior map, checked: a real ``(ny, nx)`` float array with finite values in (0, 1).

    Raises:
        ConfigError: one line naming ``what`` (and the file): unreadable, not numeric (strings,
            objects, booleans), complex, not 2-D, empty, of the wrong shape, or a value that is
            NaN, infinite or outside (0, 1).
    """
    name = f"{what} ({a})" if isinstance(a, (str, Path)) else what
    p = _load_array(a, what)
    if p.dtype.kind == "c":
        raise ConfigError(f"{name}: complex values (dtype {p.dtype}); a prior map is real")
    if p.dtype.kind not in "iuf":
        raise ConfigError(f"{name}: expected a numeric array, got dtype {p.dtype}")
    if p.ndim != 2:
        raise ConfigError(f"{name}: expected a 2-D (ny, nx) = {(grid.ny, grid.nx)} array, got {p.ndim}-D shape {p.shape}")
    if p.shape != (grid.ny, grid.nx):
        raise ConfigError(f"{name}: shape {p.shape} does not match the grid (ny, nx) = {(grid.ny, grid.nx)}")
    p = np.ascontiguousarray(p, dtype=np.float64)
    bad = ~np.isfinite(p)
    if bad.any():
        iy, ix = np.argwhere(bad)[0]
        raise ConfigError(f"{name}: {int(bad.sum())} value(s) NaN or infinite, first at [iy, ix] = [{iy}, {ix}]")
    if p.min() <= 0 or p.max() >= 1:
        raise ConfigError(f"{name}: values must lie strictly inside (0, 1), got min {p.min():g}, max {p.max():g}")
    return p


def load_targets(a: ArrayOrPath, grid: GridShape, what: str = "targets") -> np.ndarray:
    """User target cells (bool ``(ny, nx)`` mask or ``(n, 2)`` int ``[iy, ix]``) as ``(n, 2)`` int64.

    Raises:
        ConfigError: one line naming ``what`` (and the file).
    """
    try:
        return _targets_to_cells(_load_array(a, what), grid)
    except ConfigError as exc:
        if isinstance(a, (str, Path)) and str(a) not in str(exc):
            raise ConfigError(f"{what} ({a}): {exc}") from None
        raise


def _load_array(a: ArrayOrPath, what: str) -> np.ndarray:
    if isinstance(a, (str, Path)):
        path = Path(a)
        if not path.is_file():
            raise ConfigError(f"{what}: file not found: {path}")
        try:
            return np.load(path, allow_pickle=False)
        except Exception as exc:  # noqa: BLE001 - report any unreadable file the same way
            why = "a pickled object array, not loaded" if "pickle" in str(exc) else str(exc).splitlines()[0]
            raise ConfigError(f"{what}: cannot read {path} as a numeric .npy array ({why})") from None
    return np.asarray(a)


def _targets_to_cells(t: np.ndarray, grid: GridShape) -> np.ndarray:
    if t.dtype == bool:
        if t.shape != (grid.ny, grid.nx):
            raise ConfigError(f"targets mask: shape {t.shape} does not match the grid {(grid.ny, grid.nx)}")
        return np.argwhere(t).astype(np.int64)
    t = np.asarray(t)
    if t.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if t.ndim != 2 or t.shape[1] != 2 or not np.issubdtype(t.dtype, np.integer):
        raise ConfigError("targets: expected a bool (ny, nx) mask or an (n, 2) integer array of [iy, ix]")
    if t[:, 0].min() < 0 or t[:, 0].max() >= grid.ny or t[:, 1].min() < 0 or t[:, 1].max() >= grid.nx:
        raise ConfigError("targets: a cell index lies outside the grid")
    if len(np.unique(t[:, 0] * grid.nx + t[:, 1])) != len(t):
        raise ConfigError("targets: at most one target per cell (duplicate cells given)")
    return t.astype(np.int64)
