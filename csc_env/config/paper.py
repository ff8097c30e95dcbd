"""The paper's numbers, in one place (Ebrahimi, Roshanian, Bataleblu, JAST 2024).

Everything that compares with the paper (``csc simulate`` / ``compare`` / ``evaluate``, the
NSGA-II summary, the figures) takes its constants from here.
"""

from __future__ import annotations

__all__ = ["PAPER_F2", "PAPER_F1", "TABLE4_DESIGN", "TABLE4_GRID", "is_table4_point",
           "is_table4_design", "paper_f2_text"]

#: The paper's headline result at the Table 4 point: f2 (fraction of uncertainty removed),
#: segregated (``True``, four teams) and not (``False``, one team), gradient controller, consensus.
PAPER_F2 = {True: 0.5389, False: 0.1299}

#: Agents of the paper's optimum (Table 4).
PAPER_F1 = 54

#: The paper's optimum design vector (Table 4): (n_cX, n_cY, N_S1..N_S4, psi0_deg, v_m_s).
TABLE4_DESIGN = (160, 112, 16, 14, 15, 9, 60.2014, 72.6563)

#: Grid of the paper's region (cells).
TABLE4_GRID = (200, 200)


def is_table4_design(x, tol: float = 1e-6) -> bool:
    """The design vector ``x`` (8 entries) is the paper's Table 4 point."""
    x = [float(v) for v in x]
    return len(x) == 8 and all(abs(a - b) <= tol for a, b in zip(x, TABLE4_DESIGN))


def is_table4_point(cfg) -> bool:
    """The config flies the paper's Table 4 mission (200 x 200 cells, x of Table 4)?"""
    return ((cfg.region.nx, cfg.region.ny) == TABLE4_GRID
            and is_table4_design(cfg.mission.design.as_vector()))


def paper_f2_text() -> str:
    """``53.89 % segregated, 12.99 % not`` (for table notes)."""
    return f"{100 * PAPER_F2[True]:.2f} % segregated, {100 * PAPER_F2[False]:.2f} % not"
