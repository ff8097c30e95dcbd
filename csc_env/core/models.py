"""Small pure functions of the model, each stating its equation (docs/model.md §3-6)."""

from __future__ import annotations

import numpy as np

__all__ = [
    "log_odds_from_prob",
    "prob_from_log_odds",
    "look_increments",
    "uncertainty",
    "consensus_weights",
    "neighbour_graph",
    "unicycle_step",
    "wrap_angle",
]


def log_odds_from_prob(p: np.ndarray) -> np.ndarray:
    """``Q = ln(1/P - 1)`` (eq. 3). Note the sign: a likely target has a negative ``Q``."""
    return np.log1p(-p) - np.log(p)


def prob_from_log_odds(q: np.ndarray) -> np.ndarray:
    """``P = 1 / (1 + exp(Q))``, the inverse of eq. 3."""
    return 1.0 / (1.0 + np.exp(q))


def look_increments(p: float, q: float) -> tuple[float, float]:
    """Log-odds increments of one look (eq. 4): ``(ln(q/p), ln((1-q)/(1-p)))`` for Z = 1, 0."""
    return float(np.log(q / p)), float(np.log((1.0 - q) / (1.0 - p)))


def uncertainty(log_odds: np.ndarray, k_phi: float) -> np.ndarray:
    """``phi = exp(-k_phi |Q|)`` (eq. 6): 1 at P = 0.5, towards 0 as P nears 0 or 1."""
    return np.exp(-k_phi * np.abs(log_odds))


def neighbour_graph(pos: np.ndarray, comm_range: float | None) -> np.ndarray:
    """``(n, n)`` bool adjacency including self: ``||mu_i - mu_j|| <= R_c`` (sec. 2)."""
    n = len(pos)
    if comm_range is None:
        return np.ones((n, n), dtype=bool)
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    return d2 <= comm_range * comm_range


def consensus_weights(adjacency: np.ndarray) -> np.ndarray:
    """Consensus weights of eq. 5 (Hu et al. 2012) for one fusing team of ``N`` agents.

    ``w_ij = 1/N`` for neighbours ``j != i``; ``w_ii = 1 - (n_i - 1)/N`` with ``n_i`` the number
    of neighbours including ``i``; 0 otherwise. Rows sum to 1; the matrix is symmetric for a
    symmetric graph.
    """
    a = np.asarray(adjacency, dtype=bool)
    n = a.shape[0]
    w = a.astype(np.float64) / n
    np.fill_diagonal(w, 0.0)
    n_i = a.sum(axis=1)  # includes self
    w[np.arange(n), np.arange(n)] = 1.0 - (n_i - 1) / n
    return w


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def unicycle_step(pos: np.ndarray, heading: np.ndarray, speed: float, turn_rate: np.ndarray,
                  dt: float, turn_rate_max: float, width: float, height: float,
                  boundary: str = "reflect"):
    """One step of the unicycle model (sec. 2) with turn-rate clipping (eq. 10).

    ``psi += clip(u, -psi_dot_max, psi_dot_max) dt``, then ``x += v cos(psi) dt``,
    ``y += v sin(psi) dt``. With ``boundary="reflect"`` a UAV whose next position would leave
    the region has its heading mirrored off that wall (``psi -> pi - psi`` for a side wall,
    ``psi -> -psi`` for the bottom or top) and moves with the mirrored heading; if rounding
    of the mirrored heading still puts it outside a wall (a UAV flying along a wall), it is
    mirrored off that wall too.

    Args:
        pos: ``(..., 2)`` positions (m); heading, turn_rate: ``(...)`` (rad, rad/s).

    Returns:
        ``(new_pos, new_heading, reflected)`` with ``reflected`` a bool array.
    """
    u = np.clip(turn_rate, -turn_rate_max, turn_rate_max)
    psi = heading + u * dt
    step = speed * dt
    nxp = pos[..., 0] + step * np.cos(psi)
    nyp = pos[..., 1] + step * np.sin(psi)
    if boundary == "reflect":
        reflected = np.zeros(np.shape(psi), dtype=bool)
        # twice: a UAV on one wall flying along it can be put a hair outside it by the
        # rounding of the mirrored heading; it is then mirrored off that wall too
        for _ in range(2):
            out_x = (nxp < 0.0) | (nxp > width)
            out_y = (nyp < 0.0) | (nyp > height)
            if not (out_x | out_y).any():
                break
            reflected |= out_x | out_y
            psi = np.where(out_x, np.pi - psi, psi)
            psi = np.where(out_y, -psi, psi)
            nxp = pos[..., 0] + step * np.cos(psi)
            nyp = pos[..., 1] + step * np.sin(psi)
    else:
        reflected = np.zeros(np.shape(psi), dtype=bool)
    new_pos = np.stack([nxp, nyp], axis=-1)
    return new_pos, wrap_angle(psi), reflected
