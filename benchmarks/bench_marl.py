"""Rollout speed of the MARL paths, side by side: agent-steps per second with a policy in the loop.

One run, one process, one thread (``OMP_NUM_THREADS=1``, ``torch.set_num_threads(1)``), at the
small (8 UAVs) and the paper (54 UAVs) scale:

* ``wrapper``: TorchRL's generic ``PettingZooWrapper`` over one ``csc_env.parallel_env``;
* ``batched``: the project's :class:`csc_train.marl.torchrl_env.CSCTorchRLEnv` (B missions as one core batch),
  with the global state (what MAPPO's critic needs) and without it (``return_state=False``);
* ``sb3``: the SB3 adapter :class:`csc_train.sb3.vec_env.CSCVecEnv` (the same core batch);
* ``rllib``: one RLlib ``MultiAgentEnvRunner`` (what each Ray env-runner actor runs) sampling
  with its PPO RLModule, in this process (``num_env_runners=0``).

Every path runs the same small policy: an MLP ``obs -> 64 -> 1`` (tanh) shared by the UAVs
(RLlib: its default PPO module with one hidden layer of 64). Each path reports agent-steps per
wall second and per CPU second of the process (on a shared machine the latter is what one
dedicated core gives); ratios are of the CPU-second rates, to the wrapper's.

    OMP_NUM_THREADS=1 python benchmarks/bench_marl.py [--seconds 3] [--obs-window 11] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]


def _mlp(d: int):
    import torch

    torch.manual_seed(0)
    return torch.nn.Sequential(torch.nn.Linear(d, 64), torch.nn.Tanh(), torch.nn.Linear(64, 1),
                               torch.nn.Tanh())


def _timed(step, agents_per_step: int, seconds: float) -> tuple[float, float]:
    """Agent-steps per wall second and per CPU second of this process, calling ``step()`` for
    about ``seconds`` (after one warm-up call). On a shared machine the CPU-second rate is what
    one dedicated core would give."""
    step()
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while True:
        step()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n * agents_per_step / dt, n * agents_per_step / (time.process_time() - c0)


def _stepper(env, policy):
    """``step()``: one policy step of the TorchRL ``env``, resetting it when every copy is done."""
    import torch

    state = {"td": env.reset()}

    def step():
        with torch.no_grad():
            td = policy(state["td"])
        nxt = env.step(td)["next"]
        state["td"] = env.reset() if bool(nxt["done"].all()) else nxt

    return step


def bench_wrapper(cfg, seconds: float) -> float:
    from tensordict.nn import TensorDictModule
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    import csc_env

    env = PettingZooWrapper(env=csc_env.parallel_env(cfg), return_state=True)
    d = env.observation_spec["uav", "observation"].shape[-1]
    policy = TensorDictModule(_mlp(d), in_keys=[("uav", "observation")], out_keys=[("uav", "action")])
    n = len(env.group_map["uav"])
    step = _stepper(env, policy)
    return _timed(step, n, seconds)


def bench_batched(cfg, copies: int, seconds: float, state: bool = True) -> float:
    from tensordict.nn import TensorDictModule

    from csc_train.marl.torchrl_env import CSCTorchRLEnv

    env = CSCTorchRLEnv(cfg, n_copies=copies, seed=0, return_state=state)
    d = env.full_observation_spec_unbatched["uav", "observation"].shape[-1]
    policy = TensorDictModule(_mlp(d), in_keys=[("uav", "observation")], out_keys=[("uav", "action")])
    step = _stepper(env, policy)
    return _timed(step, copies * env.n_agents, seconds)


def bench_sb3(cfg, copies: int, seconds: float) -> float:
    import torch

    from csc_train.sb3.vec_env import CSCVecEnv

    venv = CSCVecEnv(cfg, n_copies=copies, seed=0)
    net = _mlp(venv.observation_space.shape[0])
    state = {"obs": venv.reset()}

    def step():
        with torch.no_grad():
            a = net(torch.as_tensor(state["obs"])).numpy()
        state["obs"], *_ = venv.step(a)

    return _timed(step, venv.num_envs, seconds)


def bench_rllib(cfg, seconds: float) -> float:
    from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner

    from csc_train.rllib.rllib_run import PPOSettings, RLlibRunConfig, build_ppo_config

    rc = RLlibRunConfig(ppo=PPOSettings(fcnet_hiddens=[64]))
    config = build_ppo_config(rc, cfg, seed=0, num_env_runners=0)
    runner = MultiAgentEnvRunner(config=config)
    n = cfg.n_agents
    steps = int(cfg.mission.n_steps)
    counted = {"agent_steps": 0}

    def step():
        eps = runner.sample(num_timesteps=steps, random_actions=False)
        counted["agent_steps"] = sum(e.env_steps() for e in eps) * n

    step()
    total, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        step()
        total += counted["agent_steps"]
    rates = total / (time.perf_counter() - t0), total / (time.process_time() - c0)
    runner.stop()
    return rates


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seconds", type=float, default=3.0, help="timed seconds per measurement")
    p.add_argument("--obs-window", type=int, default=11,
                   help="env.obs_window (11: the training configs'; 21: the env default)")
    p.add_argument("--small-copies", type=int, default=32)
    p.add_argument("--paper-copies", type=int, default=16)
    p.add_argument("--skip", default="", help="comma-separated paths to skip (e.g. rllib)")
    p.add_argument("--out", default=None, help="folder for bench_marl.json / .md")
    a = p.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    from csc_env.config import load_config

    skip = {s for s in a.skip.split(",") if s}
    load0 = os.getloadavg()
    rows = []
    for scale, copies in (("small", a.small_copies), ("paper", a.paper_copies)):
        cfg = load_config(ROOT / "configs" / f"{scale}.yaml",
                          overrides={"env.obs_window": a.obs_window})
        res = {}
        if "wrapper" not in skip:
            res["wrapper"] = bench_wrapper(cfg, a.seconds)
        if "batched" not in skip:
            res[f"batched (B={copies})"] = bench_batched(cfg, copies, a.seconds)
            res[f"batched, no state (B={copies})"] = bench_batched(cfg, copies, a.seconds, False)
        if "sb3" not in skip:
            res[f"sb3 (B={copies})"] = bench_sb3(cfg, copies, a.seconds)
        if "rllib" not in skip:
            res["rllib env runner"] = bench_rllib(cfg, a.seconds)
        base = res.get("wrapper", (None, None))[1]
        for path, (rate, cpu_rate) in res.items():
            rows.append({"scale": scale, "n_agents": cfg.n_agents, "path": path,
                         "agent_steps_per_s": rate, "agent_steps_per_cpu_s": cpu_rate,
                         "vs_wrapper": cpu_rate / base if base else None})
            print(f"{scale:5s} {cfg.n_agents:3d} UAVs  {path:30s} {rate:10,.0f} /s wall "
                  f"{cpu_rate:10,.0f} /CPU-s" + (f"  x{cpu_rate / base:6.1f}" if base else ""),
                  flush=True)
    load1 = os.getloadavg()
    doc = {"obs_window": a.obs_window, "seconds": a.seconds, "threads": 1,
           "loadavg_1min_start_end": [load0[0], load1[0]], "cpus": os.cpu_count(), "rows": rows}
    print(f"load average (1 min) {load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} cores")
    if a.out:
        from csc_env.runs.files import write_text

        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        write_text(out / "bench_marl.json", json.dumps(doc, indent=1))
        lines = ["| scale | UAVs | path | agent-steps/s (wall) | agent-steps per CPU-s | x wrapper |",
                 "|---|---|---|---|---|---|"]
        for r in rows:
            ratio = f"{r['vs_wrapper']:.1f}" if r["vs_wrapper"] else ""
            lines.append(f"| {r['scale']} | {r['n_agents']} | {r['path']} | "
                         f"{r['agent_steps_per_s']:,.0f} | {r['agent_steps_per_cpu_s']:,.0f} | {ratio} |")
        lines.append(f"\nobs_window {a.obs_window}, 1 thread, {a.seconds:g} s each; load average "
                     f"{load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} shared cores.")
        write_text(out / "bench_marl.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
