"""Speed of the simulation core: one step with the full Voronoi pass, against plain numpy.

A *core step* is what the paper's controller needs per ``dt``: move (eq. 10 clip, unicycle),
sense (eq. 1, 4), fuse (eq. 5), update the uncertainty (eq. 6) and the Voronoi masses and
centroids of every agent of every team (eqs. 8-9). The benchmark flies whole missions with a
turn-to-centroid controller (the closed-form ``exact`` solver of docs/model.md §7; its own time is not
counted) and reports, for ``configs/paper.yaml`` and ``configs/small.yaml``, segregated and not:

* ``core_us``: the csc_env core step (``Simulation.step`` + ``Simulation.voronoi_moments``);
* ``step_us`` / ``voronoi_us``: its two parts; ``voronoi_brute_us``: the brute-force Voronoi
  kernel (every cell x every team agent, the reference twin) for comparison;
* ``numpy_us``: the same step written as a straightforward vectorised numpy implementation
  (below, :class:`NumpyStep`), and ``speedup = numpy_us / core_us``;
* ``obs_us``: one :class:`~csc_env.envs.observation.ObservationBuilder` build for all agents;
* for small.yaml also a batch of ``--batch`` copies (the RL adapter's shape): core step and
  observation build per batch, and agent-steps/s of core + observations.

Each number is the median over all steps of ``--repeats`` missions (after a warm-up mission
that compiles the numba kernels) of the time of one step; the mean is printed beside the core
time (it includes the start-up steps and any preemption on a shared machine). Run with one thread::

    OMP_NUM_THREADS=1 python benchmarks/bench_core.py
    OMP_NUM_THREADS=1 python benchmarks/bench_core.py --repeats 7 --json results/bench_core.json
    OMP_NUM_THREADS=1 python benchmarks/bench_core.py --repeats 1 --general   # + R_c = 3 km

Target (issue 2): a paper-scale core step in at most 0.2 ms on one core, about 15x faster than
the straightforward numpy step.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def turn_to_centroid(pos, heading, centroid, dt, umax):
    """The exact solver of docs/model.md §7: ``u = clip(wrap(atan2(C - mu) - psi) / dt)``, 0 if no C."""
    d = centroid - pos
    err = (np.arctan2(d[..., 1], d[..., 0]) - heading + np.pi) % (2 * np.pi) - np.pi
    u = np.clip(err / dt, -umax, umax)
    return np.where(np.isfinite(u), u, 0.0)


class NumpyStep:
    """The core step as a straightforward vectorised numpy implementation (the baseline).

    Same model (shared team maps, consensus ``Q += (1/N) sum v``, own-sub-area looks,
    ``phi = exp(-k |Q|)``, nearest-agent Voronoi with ``argmin``), written the way one would
    first write it in numpy: per agent a footprint mask over its bounding box with
    ``np.random.Generator`` draws, the uncertainty recomputed over the whole map, and per team a
    ``(N_t, cells)`` distance matrix for the Voronoi assignment.
    """

    def __init__(self, sim, seed=0):
        self.sim = sim
        g = sim.grid
        self.rng = np.random.default_rng(seed)
        self.X, self.Y = np.meshgrid(g.xs, g.ys)
        lay = sim.layout
        self.teams = [np.flatnonzero(lay.team_of_agent == t) for t in range(lay.n_teams)]
        self.cells = []
        for (ix0, ix1, iy0, iy1) in lay.rects:
            self.cells.append((self.X[iy0:iy1, ix0:ix1].ravel(), self.Y[iy0:iy1, ix0:ix1].ravel(),
                               (slice(iy0, iy1), slice(ix0, ix1))))

    def reset(self):
        s = self.sim
        self.pos = s.layout.start_pos.copy()
        self.heading = s.layout.start_heading.copy()
        self.Q = s.log_odds0[0].copy()
        self.target = s.target_id[0] >= 0
        self.phi = np.exp(-s.k_phi * np.abs(self.Q))

    def step(self, u):
        s, g, lay = self.sim, self.sim.grid, self.sim.layout
        cfg = s.cfg
        u = np.clip(u, -cfg.uav.turn_rate_max_rad_s, cfg.uav.turn_rate_max_rad_s)
        psi = self.heading + u * s.dt
        nxt = self.pos + s.speed * s.dt * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        out_x = (nxt[:, 0] < 0) | (nxt[:, 0] > g.width)
        out_y = (nxt[:, 1] < 0) | (nxt[:, 1] > g.height)
        psi = np.where(out_x, np.pi - psi, psi)
        psi = np.where(out_y, -psi, psi)
        self.pos = self.pos + s.speed * s.dt * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        self.heading = (psi + np.pi) % (2 * np.pi) - np.pi
        R = s.footprint_radius
        for i in range(s.n_agents):
            t = lay.team_of_agent[i]
            ix0, ix1, iy0, iy1 = lay.rects[t]
            x, y = self.pos[i]
            a = max(ix0, int((x - R) / g.dx)); b = min(ix1, int((x + R) / g.dx) + 1)
            c = max(iy0, int((y - R) / g.dy)); d = min(iy1, int((y + R) / g.dy) + 1)
            if a >= b or c >= d:
                continue
            m = (self.X[c:d, a:b] - x) ** 2 + (self.Y[c:d, a:b] - y) ** 2 <= R * R
            pz = np.where(self.target[c:d, a:b], s.p, s.q)
            z = self.rng.random(m.shape) < pz
            v = np.where(z, s.inc_hit, s.inc_miss) * s._scale[t]
            self.Q[c:d, a:b] += np.where(m, v, 0.0)
        self.phi = np.exp(-s.k_phi * np.abs(self.Q))
        sums = [self.phi[sl].sum() for (_, _, sl) in self.cells]
        mass = np.zeros(s.n_agents)
        cx = np.zeros(s.n_agents)
        cy = np.zeros(s.n_agents)
        for t, idx in enumerate(self.teams):
            xs, ys, sl = self.cells[t]
            w = self.phi[sl].ravel()
            d2 = (xs[None] - self.pos[idx, 0:1]) ** 2 + (ys[None] - self.pos[idx, 1:2]) ** 2
            own = np.argmin(d2, axis=0)
            mass[idx] = np.bincount(own, weights=w, minlength=len(idx))
            cx[idx] = np.bincount(own, weights=w * xs, minlength=len(idx))
            cy[idx] = np.bincount(own, weights=w * ys, minlength=len(idx))
        with np.errstate(invalid="ignore", divide="ignore"):
            cen = np.stack([cx / mass, cy / mass], axis=-1)
        return sums, mass, cen


def _median_mean(xs):
    return float(np.median(xs)), float(np.mean(xs))


def bench_config(name, segregated, repeats, batch=None, overrides=None):
    from csc_env.config import load_config
    from csc_env.core import Simulation
    from csc_env.core.voronoi import voronoi_moments_bruteforce
    from csc_env.envs.observation import ObservationBuilder

    cfg = load_config(ROOT / "configs" / name, overrides=overrides or {})
    B = 1 if batch is None else batch
    sim = Simulation(cfg, batch=B, segregated=segregated, record=False)
    builder = ObservationBuilder(sim, cfg.env, speed_max=cfg.bounds.speed_m_s[1])
    umax = cfg.uav.turn_rate_max_rad_s
    lay, g = sim.layout, sim.grid
    n_steps = sim.n_steps

    def mission(extra=None):
        """Per-step times (s) of one mission: step, voronoi, extra. ``extra`` ("obs" or
        "brute") runs after each core step in missions of its own, so that its cache traffic
        does not slow the core steps timed in the plain missions."""
        sim.reset(world_seeds=list(range(B)), sensor_seeds=list(range(B)))
        times = np.zeros((n_steps, 3))
        _, cen = sim.voronoi_moments()
        out = np.empty((B, sim.n_agents, builder.size), dtype=np.float32)
        bufs = [np.empty((B, sim.n_agents)) for _ in range(3)]
        for k in range(n_steps):
            u = turn_to_centroid(sim.pos, sim.heading, cen, sim.dt, umax)
            t0 = time.perf_counter()
            sim.step(u)
            t1 = time.perf_counter()
            _, cen = sim.voronoi_moments()
            t2 = time.perf_counter()
            if extra == "obs":
                builder.build(out)
            elif extra == "brute":
                voronoi_moments_bruteforce(sim.pos, sim.phi, sim.map_of_agent,
                                           sim.team_members, lay.team_sizes, lay.rects,
                                           g.dx, g.dy, *bufs)
            times[k] = (t1 - t0, t2 - t1, time.perf_counter() - t2)
        return times

    for extra in (None, "obs", "brute"):  # warm-up: compile / load the numba caches
        mission(extra)
    t = np.concatenate([mission() for _ in range(repeats)]) * 1e6
    t_obs = np.concatenate([mission("obs")[:, 2] for _ in range(repeats)]) * 1e6
    t_brute = np.concatenate([mission("brute")[:, 2] for _ in range(max(1, repeats // 2))]) * 1e6
    core = t[:, 0] + t[:, 1]
    row = {
        "config": name, "segregated": segregated, "batch": B, "agents": sim.n_agents,
        "cells": g.nx * g.ny, "steps": n_steps, "missions": repeats,
        "core_us": _median_mean(core), "step_us": _median_mean(t[:, 0]),
        "voronoi_us": _median_mean(t[:, 1]), "voronoi_brute_us": _median_mean(t_brute),
        "obs_us": _median_mean(t_obs),
    }
    c = row["core_us"][0]
    row["core_steps_per_s"] = 1e6 / c
    row["agent_steps_per_s_core_obs"] = B * sim.n_agents * 1e6 / (c + row["obs_us"][0])
    row["overrides"] = overrides or {}
    if batch is None and sim.shared:  # the baseline models the shared-map path
        base = NumpyStep(sim)
        times = []
        for r in range(max(2, repeats // 2)):
            sim.reset(world_seeds=[0], sensor_seeds=[0])
            base.reset()
            cen = np.full((sim.n_agents, 2), np.nan)
            for _ in range(n_steps):
                u = turn_to_centroid(base.pos, base.heading, cen, sim.dt, umax)
                t0 = time.perf_counter()
                _, _, cen = base.step(u)
                times.append((time.perf_counter() - t0) * 1e6)
        row["numpy_us"] = _median_mean(np.array(times))
        row["speedup"] = row["numpy_us"][0] / c
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="missions timed per setting")
    ap.add_argument("--batch", type=int, default=32, help="copies in the batched small run")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    ap.add_argument("--general", action="store_true",
                    help="also time the general per-agent-map path (paper.yaml, R_c = 3 km)")
    args = ap.parse_args(argv)
    from tqdm.auto import tqdm

    jobs = [("paper.yaml", True, None, None), ("paper.yaml", False, None, None),
            ("small.yaml", True, None, None), ("small.yaml", False, None, None),
            ("small.yaml", True, args.batch, None)]
    if args.general:
        finite = {"fusion.comm_range_m": 3000.0}
        jobs += [("paper.yaml", True, None, finite), ("paper.yaml", False, None, finite)]
    rows = [bench_config(n, s, args.repeats, b, o)
            for n, s, b, o in tqdm(jobs, desc="bench_core")]
    hdr = (f"{'config':<11} {'seg':>3} {'B':>3} {'N':>3} {'core us':>9} {'(mean)':>7} "
           f"{'step':>7} {'voronoi':>8} {'brute':>8} {'numpy us':>9} {'x':>6} {'obs us':>8} "
           f"{'core st/s':>9} {'agent st/s':>11}")
    print(hdr)
    for r in rows:
        npu = f"{r['numpy_us'][0]:9.0f}" if "numpy_us" in r else f"{'-':>9}"
        sp = f"{r['speedup']:6.1f}" if "speedup" in r else f"{'-':>6}"
        name = r["config"] + ("*" if r["overrides"] else "")
        print(f"{name:<11} {'yes' if r['segregated'] else 'no':>3} {r['batch']:>3} "
              f"{r['agents']:>3} {r['core_us'][0]:9.1f} {r['core_us'][1]:7.1f} "
              f"{r['step_us'][0]:7.1f} {r['voronoi_us'][0]:8.1f} {r['voronoi_brute_us'][0]:8.1f} "
              f"{npu} {sp} {r['obs_us'][0]:8.1f} {r['core_steps_per_s']:9.0f} "
              f"{r['agent_steps_per_s_core_obs']:11.0f}")
    print("us per step (batch: per step of all copies), median over all steps, (mean) beside "
          "the core time; x = numpy / core; agent st/s = agents x copies / (core + obs)")
    if args.general:
        print("* general path: per-agent maps, consensus over a finite range R_c = 3 km")
    if args.json is not None:
        from csc_env.runs.files import write_json

        write_json(args.json, {"machine": platform.processor() or platform.machine(),
                               "python": platform.python_version(),
                               "load_avg": os.getloadavg(), "rows": rows})
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
