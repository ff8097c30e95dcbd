"""Throughput of the ``csc_v0`` ParallelEnv: agent-steps per second with random actions.

An agent-step is one agent's action, transition, reward and observation; one env step of ``N``
agents is ``N`` agent-steps. Observations (the full flat/dict builds), rewards and infos are
included; rendering is not. The time of one env step is split into the core step
(``Simulation.step``), the observation build, the rewards and the rest (the env's own work:
validating the action dict, building the per-agent dicts).

Run::

    python benchmarks/bench_env.py                      # paper.yaml and small.yaml
    python benchmarks/bench_env.py --episodes 5 --json results/bench_env.json

Target (issue 2): at paper scale (200 x 200 cells, 54 UAVs) >= 50 000 agent-steps/s, i.e. one
env step in <= ~1.1 ms.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np


def bench(config: str, episodes: int, seed: int = 0, overrides: dict | None = None) -> dict:
    """Time ``episodes`` full episodes (after one warm-up episode) of ``config``."""
    import csc_env

    env = csc_env.parallel_env(config, overrides=overrides or {})
    sim, builder, task = env.sim, env.builder, env.task
    # split the step time by wrapping the three pieces the env calls
    acc = {"core": 0.0, "obs": 0.0, "reward": 0.0}

    def timed(fn, key):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            acc[key] += time.perf_counter() - t0
            return out
        return wrapper

    rng = np.random.default_rng(seed)
    n = sim.n_agents
    space = env.action_space(env.possible_agents[0])

    def actions():
        if hasattr(space, "n"):
            vals = rng.integers(0, space.n, size=n)
            return dict(zip(env.possible_agents, vals))
        vals = rng.uniform(-1.0, 1.0, size=(n, 1)).astype(np.float32)
        return dict(zip(env.possible_agents, vals))

    # warm-up (numba compilation and caches)
    env.reset(seed=seed)
    while env.agents:
        env.step(actions())
    sim.step = timed(sim.step, "core")
    builder.build = timed(builder.build, "obs")
    task.rewards = timed(task.rewards, "reward")
    steps = 0
    total = 0.0
    per_episode = []
    for ep in range(episodes):
        env.reset(seed=seed + 1 + ep)
        acts = [actions() for _ in range(sim.n_steps)]  # sampled outside the timed loop
        t0 = time.perf_counter()
        for a in acts:
            env.step(a)
        dt = time.perf_counter() - t0
        per_episode.append(dt / len(acts))
        total += dt
        steps += len(acts)
    per = total / steps
    out = {
        "config": config, "agents": n, "grid": f"{sim.grid.nx}x{sim.grid.ny}",
        "obs_size": builder.size, "steps": steps,
        "step_ms": 1e3 * per,
        "core_ms": 1e3 * acc["core"] / steps,
        "obs_ms": 1e3 * acc["obs"] / steps,
        "reward_ms": 1e3 * acc["reward"] / steps,
        "agent_steps_per_s": n / per,
        "agent_steps_per_s_median_episode": n / float(np.median(per_episode)),
        "agent_steps_per_s_best_episode": n / float(np.min(per_episode)),
    }
    out["env_overhead_ms"] = out["step_ms"] - out["core_ms"] - out["obs_ms"] - out["reward_ms"]
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--configs", nargs="+", default=["configs/paper.yaml", "configs/small.yaml"])
    p.add_argument("--episodes", type=int, default=5, help="timed episodes per config")
    p.add_argument("--obs-mode", choices=["flat", "dict"], default="flat")
    p.add_argument("--action-mode", choices=["continuous", "discrete"], default="continuous")
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = p.parse_args()
    over = {"env.obs_mode": args.obs_mode, "env.action_mode": args.action_mode}
    rows = []
    try:
        from tqdm.auto import tqdm
        it = tqdm(args.configs, desc="bench_env", unit="config", leave=False)
    except ImportError:  # progress is a nicety, not a requirement
        it = args.configs
    for c in it:
        rows.append(bench(c, args.episodes, overrides=over))
    head = (f"{'config':<22} {'agents':>6} {'grid':>9} {'step ms':>8} {'core':>7} {'obs':>7} "
            f"{'reward':>7} {'env':>7} {'agent-steps/s':>14} {'best episode':>13}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"csc_v0 ParallelEnv, random actions, obs_mode={args.obs_mode}, "
          f"action_mode={args.action_mode}, {args.episodes} episodes per config, "
          f"load average {load:.2f} on {os.cpu_count()} cores (other jobs slow it down)")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['config']:<22} {r['agents']:>6} {r['grid']:>9} {r['step_ms']:>8.3f} "
              f"{r['core_ms']:>7.3f} {r['obs_ms']:>7.3f} {r['reward_ms']:>7.3f} "
              f"{r['env_overhead_ms']:>7.3f} {r['agent_steps_per_s']:>14,.0f} "
              f"{r['agent_steps_per_s_best_episode']:>13,.0f}")
    print("(ms per env step: core = Simulation.step, obs = ObservationBuilder.build, "
          "reward = SearchTask.rewards, env = the adapter's own work)")
    if args.json is not None:
        from csc_env.runs.files import write_json

        write_json(args.json, {"obs_mode": args.obs_mode, "action_mode": args.action_mode,
                               "episodes": args.episodes, "load_average": load, "results": rows})


if __name__ == "__main__":
    main()
