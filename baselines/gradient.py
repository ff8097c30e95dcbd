"""The paper's distributed gradient (Voronoi-coverage) controller (docs/model.md §7).

Zhang et al. (2017), as used by Ebrahimi et al. (2024), eqs. 7-10. Per team and step, each agent
takes the Voronoi cell of its team's sub-area nearest to it (computed from its team's positions
only), weighs it with the uncertainty of its own fused map, and turns to minimise

    J_i(u) = sum_{c in V_i} ||mu_i,k+1(u) - mu_c||^2 phi_c delta
           = A_i ||mu_i,k+1(u) - C_i||^2 + const,

with ``mu_i,k+1(u) = mu_i,k + v dt (cos(psi + u dt), sin(psi + u dt))``. Two solvers:

* ``exact`` (default): ``J_i`` only grows with the heading error to ``C_i``, so the constrained
  minimiser is ``u = clip(wrap(atan2(C_i - mu_i) - psi_i) / dt)``;
* ``gradient``: first-order steps ``u <- u - gamma dJ/du`` from ``u = 0``, with
  ``dJ/du = 2 A_i (mu_i,k+1 - C_i) . d mu_i,k+1 / du`` normalised by ``2 A_i v dt^3 ||mu_i - C_i||``
  so that ``gamma`` is scale-free, then clipped (eq. 10).

An agent with an empty Voronoi cell or ``A_i = 0`` flies straight (``u = 0``).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from csc_env.core.models import wrap_angle
from csc_env.core.simulation import Simulation
from csc_env.policy import Policy

__all__ = ["GradientPolicy", "exact_turn_rate", "gradient_turn_rate"]


def exact_turn_rate(pos: np.ndarray, heading: np.ndarray, centroid: np.ndarray,
                    dt: float, turn_rate_max: float) -> np.ndarray:
    """Closed-form minimiser of ``J_i`` (eq. 7): turn toward the centroid, clipped (eq. 10).

    ``u = clip(wrap(atan2(C_i - mu_i) - psi_i) / dt, -psi_dot_max, psi_dot_max)``: ``J_i(u) =
    A_i ||mu_i + v dt e(psi_i + u dt) - C_i||^2 + const`` grows with the angle between the new
    heading and the bearing to ``C_i``, so the best admissible ``u`` is the one closest to that
    bearing. NaN centroids (empty cells, ``A_i = 0``) give ``u = 0`` (fly straight).
    """
    d = centroid - pos
    err = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - heading)
    # np.minimum/maximum instead of np.clip: same result, a few microseconds less per step
    u = np.minimum(np.maximum(err / dt, -turn_rate_max), turn_rate_max)
    return np.where(np.isfinite(u), u, 0.0)


def gradient_turn_rate(pos: np.ndarray, heading: np.ndarray, centroid: np.ndarray,
                       speed: float, dt: float, turn_rate_max: float,
                       iterations: int = 50, step: float = 0.5) -> np.ndarray:
    """First-order minimisation of ``J_i(u)`` from ``u = 0`` (eq. 7 with ``A_i`` factored out).

    ``iterations`` steps ``u <- u - gamma g`` with ``g = (dJ/du) / (2 A_i v dt^3 ||mu_i - C_i||)``,
    then the clip of eq. 10. With ``x = u dt`` and ``err`` the heading error to ``C_i`` this is
    ``x <- x + gamma sin(err - x)``: it converges to the exact solver's ``x = wrap(err)`` for
    ``0 < gamma < 2`` (linearly, factor ``|1 - gamma|`` per step near the solution), except at
    ``|err| = pi`` exactly, where ``u = 0`` is a stationary point (a tie either way).

    Args:
        pos: ``(..., 2)`` positions ``mu_i`` (m); heading ``(...)`` (rad);
        centroid: ``(..., 2)`` ``C_i`` (m), NaN for an empty cell (gives ``u = 0``).
        speed, dt, turn_rate_max: ``v`` (m/s), step (s), ``psi_dot_max`` (rad/s).
        iterations, step: number of steps and normalised step ``gamma``.

    Returns:
        ``(...)`` turn rates (rad/s).
    """
    d0 = pos - centroid  # mu_i - C_i
    dist = np.hypot(d0[..., 0], d0[..., 1])
    ok = np.isfinite(dist) & (dist > 0)
    dist = np.where(ok, dist, 1.0)
    d0 = np.where(ok[..., None], d0, 0.0)
    u = np.zeros_like(heading)
    vdt = speed * dt
    for _ in range(iterations):
        th = heading + u * dt
        nxt = d0 + vdt * np.stack([np.cos(th), np.sin(th)], axis=-1)  # mu_k+1 - C
        dmu = vdt * dt * np.stack([-np.sin(th), np.cos(th)], axis=-1)  # d mu_k+1 / du
        grad = 2.0 * (nxt * dmu).sum(-1)  # dJ/du / A_i
        u = u - step * grad / (2.0 * vdt * dt * dt * dist)
    u = np.clip(u, -turn_rate_max, turn_rate_max)
    return np.where(ok, u, 0.0)


class GradientPolicy(Policy):
    """The paper's controller on every agent of every copy.

    Args:
        solver: ``"exact"`` or ``"gradient"``.
        iterations, step: the ``gradient`` solver's iteration count and normalised step.
    """

    name = "gradient"
    uses_observations = False

    def __init__(self, solver: str = "exact", iterations: int = 50, step: float = 0.5):
        if solver not in ("exact", "gradient"):
            raise ValueError(f"solver must be 'exact' or 'gradient', got {solver!r}")
        if int(iterations) < 1:
            raise ValueError(f"controller.gradient_iterations must be >= 1, got {iterations}")
        # the normalised iteration is x <- x + gamma sin(err - x) (x = u dt): it converges to
        # x = err for 0 < gamma < 2 and oscillates beyond
        if not 0.0 < float(step) < 2.0:
            raise ValueError(f"controller.gradient_step must be in (0, 2) for the gradient "
                             f"iterations to converge, got {step}")
        self.solver = solver
        self.iterations = int(iterations)
        self.step = float(step)

    @classmethod
    def from_config(cls, cfg) -> "GradientPolicy":
        c = cfg.controller
        return cls(solver=c.solver, iterations=c.gradient_iterations, step=c.gradient_step)

    def act(self, sim: Simulation, obs: Optional[np.ndarray] = None) -> np.ndarray:
        _, centroid = sim.voronoi_moments()  # NaN where A_i = 0 (empty cell): u = 0
        umax = sim.cfg.uav.turn_rate_max_rad_s
        if self.solver == "exact":
            return exact_turn_rate(sim.pos, sim.heading, centroid, sim.dt, umax)
        return gradient_turn_rate(sim.pos, sim.heading, centroid, sim.speed, sim.dt, umax,
                                  self.iterations, self.step)
