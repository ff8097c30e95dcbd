"""Soak test (not in CI): many random-action env steps over random valid configs.

Every step checks that observations, rewards, the global state and the simulation's maps
(log-odds, uncertainty ``phi``, positions, headings) are finite; the resident memory
(``VmRSS`` from ``/proc/self/status``) is sampled as it goes and must stay flat: after the
warm-up (numba compilation, first configs), the RSS growth from the first to the last quarter of
the samples must stay under ``--max-growth-mb``.

Run::

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/soak.py                 # 10^6 env steps
    python benchmarks/soak.py --steps 20000 --json results/soak.json        # a quick look

Each config is drawn at random (region 8..60 cells a side, 1..4 UAVs per team, segregated or
not, every fusion mode, with or without a communication range, both boundaries, flat or dict
observations, continuous or discrete actions, random sensor, prior and reward settings) and
validated by :func:`csc_env.config.load_config`; it flies ``--episodes-per-config`` episodes.

Measured 2026-12-15 (seed 1, ``OMP_NUM_THREADS=1 nice -n 10``, shared 2-core machine, loaded at
the start): 10^6 env steps (10.03 M agent-steps) over 7455 configs / 22 365 episodes in 970 s
(1031 env steps/s), no NaN/inf; RSS 181.0 MB (first quarter) -> 181.2 MB (last quarter), max 182.4 MB.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np


def rss_mb() -> float:
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def random_config(rng: np.random.Generator) -> dict:
    """A random valid config (as overrides of the defaults)."""
    nx, ny = (int(v) for v in rng.integers(8, 61, size=2))
    dx = float(rng.choice([25.0, 50.0, 100.0]))
    dy = float(rng.choice([25.0, 50.0, 100.0]))
    teams = [int(v) for v in rng.integers(1, 5, size=4)]
    dt = float(rng.choice([0.5, 1.0, 2.0]))
    steps = int(rng.integers(10, 80))
    p = float(rng.uniform(0.6, 0.99))
    q = float(rng.uniform(0.01, min(0.4, p - 0.05)))
    p_floor = float(rng.uniform(0.05, 0.5))
    p_peak = float(rng.uniform(p_floor, 0.95))
    sig_min = float(rng.uniform(0.05, 0.3) * max(nx * dx, ny * dy))
    window = int(rng.choice([3, 5, 7, 11, 21]))
    return {
        "region.width_m": nx * dx, "region.height_m": ny * dy, "region.cell_dx_m": dx, "region.cell_dy_m": dy,
        "prior.n_bumps": int(rng.integers(1, 8)), "prior.sigma_min_m": sig_min,
        "prior.sigma_max_m": sig_min * float(rng.uniform(1.0, 2.0)),
        "prior.p_floor": p_floor, "prior.p_peak": p_peak,
        "prior.n_targets": int(rng.integers(0, min(60, nx * ny) + 1)),
        "uav.altitude_m": float(rng.uniform(50, 1500)), "uav.fov_half_angle_rad": float(rng.uniform(0.05, 1.2)),
        "uav.turn_rate_max_rad_s": float(rng.uniform(0.05, 2.0)),
        "uav.boundary": str(rng.choice(["reflect", "none"])),
        "sensor.p_detect": p, "sensor.p_false_alarm": q,
        "fusion.mode": str(rng.choice(["consensus", "sum", "none"])),
        "fusion.comm_range_m": None if rng.random() < 0.5 else float(rng.uniform(50, 3000)),
        "uncertainty.k_phi": float(rng.uniform(0.05, 5.0)),
        "mission.dt_s": dt, "mission.duration_s": steps * dt, "mission.segregated": bool(rng.random() < 0.6),
        "mission.design.n_cx": int(rng.integers(1, nx)), "mission.design.n_cy": int(rng.integers(1, ny)),
        "mission.design.team_sizes": teams, "mission.design.psi0_deg": float(rng.uniform(-360, 360)),
        "mission.design.speed_m_s": float(rng.uniform(5, 200)),
        "bounds.n_cx": [1, nx - 1], "bounds.n_cy": [1, ny - 1],
        "env.obs_window": window, "env.obs_coarse": int(rng.integers(1, 9)),
        "env.obs_mode": str(rng.choice(["flat", "dict"])),
        "env.action_mode": str(rng.choice(["continuous", "discrete"])),
        "env.n_discrete_actions": int(rng.choice([3, 5, 7])),
        "env.reward.w_uncertainty": float(rng.uniform(0, 2)), "env.reward.w_detection": float(rng.uniform(0, 1)),
        "env.reward.w_outside": float(rng.uniform(0, 1)), "env.reward.team_credit": float(rng.uniform(0, 1)),
    }


def _leaves(x, out: list) -> list:
    if isinstance(x, dict):
        for v in x.values():
            _leaves(v, out)
    else:
        out.append(x)
    return out


def _finite(x, what: str, where: str) -> None:
    """Raise if any float in ``x`` (an array, a number or nested dicts of them) is NaN or inf."""
    leaves = _leaves(x, [])
    arrays = [a for a in leaves if isinstance(a, np.ndarray)]
    scalars = [a for a in leaves if not isinstance(a, np.ndarray)]
    if arrays and len({a.shape for a in arrays}) == 1 and all(a.dtype.kind == "f" for a in arrays):
        ok = bool(np.isfinite(np.stack(arrays)).all())  # one check for all agents
    else:
        ok = all(a.dtype.kind not in "fc" or bool(np.isfinite(a).all()) for a in arrays)
    if scalars:
        ok = ok and bool(np.isfinite(np.asarray(scalars, dtype=np.float64)).all())
    if not ok:
        raise AssertionError(f"non-finite {what} at {where}")


class _Stop(Exception):
    pass


def soak(total_steps: int, seed: int, episodes_per_config: int, log_every: int,
         max_seconds: float = math.inf) -> dict:
    """Run the soak; it stops early (``stopped_early``) at ``max_seconds`` or on Ctrl-C / SIGTERM."""
    import signal

    def _term(signum, frame):
        raise KeyboardInterrupt
    old = signal.signal(signal.SIGTERM, _term)
    state: dict = {}
    try:
        _soak(state, total_steps, seed, episodes_per_config, log_every, max_seconds)
        state["stopped_early"] = False
    except (KeyboardInterrupt, _Stop):
        state["stopped_early"] = True
    finally:
        signal.signal(signal.SIGTERM, old)
    return _summary(state)


def _summary(state: dict) -> dict:
    samples = state["samples"]
    wall = time.perf_counter() - state["t0"]
    q = max(1, len(samples) // 4)
    first = float(np.median([m for _, m in samples[:q]])) if samples else math.nan
    last = float(np.median([m for _, m in samples[-q:]])) if samples else math.nan
    return {"env_steps": state["steps"], "agent_steps": state["agent_steps"], "configs": state["configs"],
            "episodes": state["episodes"], "stopped_early": state["stopped_early"], "wall_s": wall,
            "env_steps_per_s": state["steps"] / wall, "rss_mb_first_quarter": first,
            "rss_mb_last_quarter": last, "rss_growth_mb": last - first,
            "rss_max_mb": max((m for _, m in samples), default=math.nan), "samples": samples,
            "seed": state["seed"]}


def _soak(state: dict, total_steps: int, seed: int, episodes_per_config: int, log_every: int,
          max_seconds: float) -> None:
    import csc_env
    from csc_env.config import load_config

    rng = np.random.default_rng(seed)
    steps = agent_steps = configs = episodes = 0
    samples: list[tuple[int, float]] = []
    t0 = time.perf_counter()
    state.update(steps=0, agent_steps=0, configs=0, episodes=0, samples=samples, t0=t0, seed=seed)
    next_log = log_every
    while steps < total_steps:
        overrides = random_config(rng)
        cfg = load_config(None, overrides=overrides)
        env = csc_env.parallel_env(cfg)
        configs += 1
        where_cfg = f"config {configs} (seed {seed})"
        for ep in range(episodes_per_config):
            obs, infos = env.reset(seed=int(rng.integers(0, 2**31 - 1)))
            _finite(obs, "observation", where_cfg)
            while env.agents and steps < total_steps:
                space = env.action_space(env.agents[0])
                if hasattr(space, "n"):
                    acts = {a: int(v) for a, v in zip(env.agents, rng.integers(0, space.n, len(env.agents)))}
                else:
                    acts = {a: rng.uniform(-1, 1, size=(1,)).astype(np.float32) for a in env.agents}
                n = len(env.agents)
                obs, rew, term, trunc, infos = env.step(acts)
                steps += 1
                agent_steps += n
                state.update(steps=steps, agent_steps=agent_steps, configs=configs, episodes=episodes)
                where = f"{where_cfg}, episode {ep}, step {env.sim.k}"
                _finite(obs, "observation", where)
                _finite(rew, "reward", where)
                _finite(env.state(), "state", where)
                sim = env.sim
                for name in ("log_odds", "phi", "pos", "heading", "team_phi_sum"):
                    if hasattr(sim, name):
                        _finite(getattr(sim, name), f"sim.{name}", where)
                if steps >= next_log:
                    samples.append((steps, rss_mb()))
                    rate = steps / (time.perf_counter() - t0)
                    print(f"{steps:>9} env steps  {agent_steps:>10} agent-steps  {configs:>5} configs  "
                          f"{rate:8.0f} steps/s  RSS {samples[-1][1]:7.1f} MB", file=sys.stderr, flush=True)
                    next_log += log_every
                    if time.perf_counter() - t0 > max_seconds:
                        raise _Stop
            episodes += 1
            state["episodes"] = episodes
        env.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=1_000_000, help="env steps in all (default 10^6)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes-per-config", type=int, default=3)
    ap.add_argument("--log-every", type=int, default=20_000)
    ap.add_argument("--max-growth-mb", type=float, default=50.0,
                    help="allowed RSS growth from the first to the last quarter of the samples")
    ap.add_argument("--max-minutes", type=float, default=math.inf,
                    help="stop at the first log point after this long (reported as stopped_early)")
    ap.add_argument("--json", help="write the result here")
    args = ap.parse_args(argv)
    res = soak(args.steps, args.seed, args.episodes_per_config, args.log_every, args.max_minutes * 60)
    print(json.dumps({k: v for k, v in res.items() if k != "samples"}, indent=2))
    if args.json:
        from csc_env.runs.files import write_json

        write_json(Path(args.json), res)
    if not res["rss_growth_mb"] < args.max_growth_mb:
        print(f"FAIL: RSS grew by {res['rss_growth_mb']:.1f} MB", file=sys.stderr)
        return 1
    print(f"ok: no NaN/inf in {res['env_steps']} env steps; memory flat"
          + (" (stopped early)" if res["stopped_early"] else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
