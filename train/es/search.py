"""Evolution strategies on the mission's own f2: OpenAI-ES on the actor of a PPO checkpoint.

Salimans et al. 2017, "Evolution Strategies as a Scalable Alternative to Reinforcement Learning".
Each iteration draws ``pairs`` directions ``eps_i ~ N(0, I)`` in the actor's parameter space and
flies the deterministic actor at ``theta + sigma eps_i`` and ``theta - sigma eps_i`` (antithetic
pairs) on ``worlds`` training worlds, every member on the same worlds and sensor seeds (common
random numbers: the members differ only in their weights). A member's fitness is its mean f2 over
those worlds, replaced by its centred rank ``u`` in ``[-1/2, 1/2]``; the gradient estimate

    g = sum_i (u(theta + sigma eps_i) - u(theta - sigma eps_i)) eps_i / (2 pairs sigma)

is stepped up by Adam. The fitness is the paper's objective of the whole mission, the team's
uncertainty removed, so no credit has to be assigned between agents or steps, and no critic is
learned: the search needs only the missions' outcomes.

The population flies as one batch of the one simulation core (``2 pairs worlds`` copies of one
:class:`~csc_env.core.Simulation`, the observations of :class:`~csc_env.envs.observation.
ObservationBuilder` exactly as :class:`~csc_train.sb3.policy.SB3Policy` builds them), the members'
networks as one batched matmul (:class:`PopulationActor`). The result is the starting checkpoint
with new actor weights: an ordinary SB3 PPO zip that ``ppo:PATH`` flies.

Every iteration is a pure function of the run's state (``theta``, Adam's moments, the iteration)
and the config: its directions come from a generator seeded by ``(seed, iteration)`` and its
worlds from ``episode_seeds(seed, iteration, j)``, so a resumed run is the uninterrupted one.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
import torch
import yaml
from gymnasium import spaces
from tqdm.auto import tqdm

from csc_env.config import ConfigError
from csc_env.core import Simulation, episode_seeds, make_world
from csc_env.envs.observation import ObservationBuilder
from csc_env.experiment.runner import csv_text
from csc_env.runs.files import atomic_write, write_json, write_text
from csc_env.runs.folders import RunFolder
from csc_env.runs.procs import sigterm_raises
from csc_train.es.config import ESConfig
from csc_train.sb3.policy import SB3Policy
from csc_train.sb3.vec_env import action_to_unit
from csc_train.sb3.widen import widen_observation, widened_space

__all__ = ["PopulationActor", "centred_ranks", "es_gradient", "Adam", "fly_population",
           "train_es_run", "ES_RUN_FILES", "ES_CURVE_COLUMNS"]

_ACTIVATIONS = {torch.nn.Tanh: torch.tanh, torch.nn.ReLU: torch.relu}


class PopulationActor:
    """The deterministic actor of an SB3 ``ActorCriticPolicy`` as a flat parameter vector, and
    the batched forward pass of many members at once.

    The actor is the chain ``pi_features_extractor`` (its ``Linear`` / activation layers, e.g.
    the shared trunk), ``mlp_extractor.policy_net``, ``action_net``. ``layers="head"`` searches
    only the last two ``Linear`` layers; the others stay those of the checkpoint.
    ``layers="added"`` searches only the first layer's weights of the last ``added`` inputs (the
    observation parts an ES config's ``add_inputs`` appended): every other weight stays.

    Raises:
        ConfigError: an actor with other layers than ``Linear``, ``Tanh`` and ``ReLU``, or an
            action space other than ``Discrete`` or a one-dimensional ``Box``.
    """

    def __init__(self, policy, layers: str = "all", added: int = 0):
        self.policy = policy
        space = policy.action_space
        if not (isinstance(space, spaces.Discrete)
                or (isinstance(space, spaces.Box) and space.shape == (1,))):
            raise ConfigError(f"es: the actor's action space must be Discrete or a 1-d Box, got "
                              f"{space} (an action-chunking checkpoint cannot be searched)")
        self.space = space
        chain = []  # (Linear, activation or None)
        mods = list(getattr(policy.pi_features_extractor, "net", torch.nn.Sequential()))
        mods += list(policy.mlp_extractor.policy_net) + [policy.action_net]
        for m in mods:
            if isinstance(m, torch.nn.Linear):
                chain.append([m, None])
            elif type(m) in _ACTIVATIONS and chain and chain[-1][1] is None:
                chain[-1][1] = _ACTIVATIONS[type(m)]
            elif not isinstance(m, torch.nn.Flatten):
                raise ConfigError(f"es: cannot search an actor with a {type(m).__name__} layer")
        self.chain = [(lin, act) for lin, act in chain]
        self.added = 0
        if layers == "added":
            first = self.chain[0][0]
            if not 0 < added < first.in_features:
                raise ConfigError(f"es: layers: added searches the weights of the inputs "
                                  f"add_inputs appended, and this run adds {added}")
            self.added = int(added)
            self.searched = [first.weight]  # its last `added` columns (see theta / write)
            self.n_fixed = len(self.chain)
            self.shapes = [(first.out_features, self.added)]
            self.sizes = [first.out_features * self.added]
            return
        searched = self.chain if layers == "all" else self.chain[-2:]
        self.searched = [t for lin, _ in searched for t in (lin.weight, lin.bias)]
        self.n_fixed = len(self.chain) - len(searched)
        self.shapes = [tuple(t.shape) for t in self.searched]
        self.sizes = [t.numel() for t in self.searched]

    @property
    def size(self) -> int:
        return int(sum(self.sizes))

    def theta(self) -> torch.Tensor:
        """The searched parameters now, flat (float64)."""
        if self.added:
            return self.searched[0].detach()[:, -self.added:].reshape(-1).double()
        return torch.cat([t.detach().reshape(-1) for t in self.searched]).double()

    def _unpack(self, flat: torch.Tensor) -> list:
        out, i = [], 0
        for s, n in zip(self.shapes, self.sizes):
            out.append(flat[:, i:i + n].reshape(flat.shape[0], *s).float())
            i += n
        return out

    def write(self, theta: torch.Tensor) -> None:
        """Set the policy's searched parameters to ``theta`` (flat)."""
        with torch.no_grad():
            if self.added:
                self.searched[0][:, -self.added:] = self._unpack(theta[None])[0][0]
                return
            for t, new in zip(self.searched, self._unpack(theta[None])):
                t.copy_(new[0])

    def forward(self, flat: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """Actor outputs ``(P, R, A)`` of members ``flat (P, n)`` on observations ``(P, R, D)``:
        member ``p`` sees its own rows ``x[p]``."""
        mine = self._unpack(flat)
        h = x
        with torch.no_grad():
            for j, (lin, act) in enumerate(self.chain):
                if j == 0 and self.added:
                    # the fixed columns, then each member's own columns of the added inputs
                    k = self.added
                    h = torch.nn.functional.linear(h[..., :-k], lin.weight[:, :-k], lin.bias) \
                        + torch.bmm(h[..., -k:], mine[0].transpose(1, 2))
                elif j < self.n_fixed:
                    h = torch.nn.functional.linear(h, lin.weight, lin.bias)
                else:
                    k = 2 * (j - self.n_fixed)
                    W, b = mine[k], mine[k + 1]
                    h = torch.baddbmm(b[:, None], h, W.transpose(1, 2))
                if act is not None:
                    h = act(h)
        return h

    def turn_rates(self, flat: torch.Tensor, x: torch.Tensor, umax: float) -> np.ndarray:
        """Turn rates ``(P, R)`` (rad/s) as :class:`SB3Policy` flies the actor: the rate of the
        largest logit (discrete) or the mean action clipped to ``[-1, 1]`` (eq. 10)."""
        out = self.forward(flat, x)
        a = out.argmax(-1) if isinstance(self.space, spaces.Discrete) else out[..., 0]
        return action_to_unit(a.numpy(), self.space).reshape(a.shape) * umax


def centred_ranks(f: np.ndarray) -> np.ndarray:
    """Ranks of ``f`` scaled to ``[-1/2, 1/2]`` (ties broken by position; Salimans et al.'s
    fitness shaping)."""
    f = np.asarray(f, dtype=np.float64)
    if len(f) < 2:
        return np.zeros(len(f))
    ranks = np.empty(len(f))
    ranks[np.argsort(f, kind="stable")] = np.arange(len(f))
    return ranks / (len(f) - 1) - 0.5


def es_gradient(f_plus: np.ndarray, f_minus: np.ndarray, eps: torch.Tensor,
                sigma: float) -> torch.Tensor:
    """The antithetic ES gradient estimate from the fitnesses of ``theta + sigma eps_i``
    (``f_plus``) and ``theta - sigma eps_i`` (``f_minus``), both ranked together."""
    u = centred_ranks(np.concatenate([f_plus, f_minus]))
    n = len(f_plus)
    w = torch.as_tensor(u[:n] - u[n:], dtype=eps.dtype)
    return (w[:, None] * eps).sum(0) / (2 * n * sigma)


class Adam:
    """Adam (Kingma & Ba) for gradient *ascent* on a flat vector; its state is three tensors and
    a step count (checkpointed with the run)."""

    def __init__(self, size: int, lr: float, beta1: float = 0.9, beta2: float = 0.999,
                 eps: float = 1e-8):
        self.lr, self.beta1, self.beta2, self.eps = lr, beta1, beta2, eps
        self.m = torch.zeros(size, dtype=torch.float64)
        self.v = torch.zeros(size, dtype=torch.float64)
        self.t = 0

    def step(self, g: torch.Tensor) -> torch.Tensor:
        """The ascent step for gradient ``g``."""
        self.t += 1
        self.m = self.beta1 * self.m + (1 - self.beta1) * g
        self.v = self.beta2 * self.v + (1 - self.beta2) * g * g
        m_hat = self.m / (1 - self.beta1 ** self.t)
        v_hat = self.v / (1 - self.beta2 ** self.t)
        return self.lr * m_hat / (torch.sqrt(v_hat) + self.eps)


def fly_population(cfg, observation, actor: PopulationActor, flat: torch.Tensor,
                   world_seeds: Sequence[int], sensor_seeds: Sequence[int]) -> np.ndarray:
    """f2 ``(P, M)`` of each member (rows of ``flat``) on each of the ``M`` worlds, all ``P M``
    missions one batch of the core; ``observation`` is the policy's
    :meth:`SB3Policy.observation_settings` for ``cfg``."""
    P, M = flat.shape[0], len(world_seeds)
    worlds = [make_world(cfg, w) for w in world_seeds]  # made once, flown by every member
    sim = Simulation(cfg, batch=P * M, record=False)
    sim.reset(worlds=worlds * P, sensor_seeds=list(sensor_seeds) * P)
    builder = ObservationBuilder(sim, observation.env, speed_max=observation.speed_max)
    umax = float(cfg.uav.turn_rate_max_rad_s)
    N = sim.n_agents
    while not sim.done:
        x = torch.as_tensor(builder.build(), dtype=torch.float32).reshape(P, M * N, -1)
        sim.step(actor.turn_rates(flat, x, umax).reshape(P * M, N))
    return sim.removed().sum(1).reshape(P, M)


# ---------------------------------------------------------------------------------------------
# ``csc train --config configs/es_small.yaml``: the run folder

#: columns of an ES run's evaluations.csv (one row per evaluation of the centre)
ES_CURVE_COLUMNS = ("iteration", "missions", "agent_steps", "wall_time_s", "train_f2_mean",
                    "eval_f2_mean", "eval_f2_sd", "step_norm")
#: what an ES run folder holds (``state.pt``: the search's state, for ``--resume``)
ES_RUN_FILES = ("config.yaml", "evaluations.csv", "state.pt", "best.zip", "final.zip", "final.json")


def _directions(seed: int, iteration: int, pairs: int, size: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(int(np.random.SeedSequence([int(seed), int(iteration)])
                                            .generate_state(1, dtype=np.uint64)[0] >> 1))
    return torch.randn(pairs, size, generator=gen, dtype=torch.float64)


def train_es_run(es: ESConfig, run: "str | Path", progress: bool = False, resume: bool = False,
                 log: Callable[[str], None] = print):
    """Run (or ``resume``) ``es`` in the folder ``run``; returns the model (``final.zip``).

    The folder gets ``config.yaml`` (the resolved config), ``evaluations.csv`` (the learning
    curve: per evaluation the iteration, missions and agent-steps flown, wall time without the
    evaluations, the centre's mean f2 on the held-out worlds), ``state.pt`` (the search's state,
    written atomically at every evaluation: ``--resume`` continues from it), ``best.zip`` (the
    centre of the best evaluation), ``final.zip`` and ``final.json`` (the run's record).

    Raises:
        ConfigError: a fresh run into a folder holding a run, a resume of a folder without one,
            another process holding the folder, or an unusable starting checkpoint.
    """
    run = Path(run)
    folder = RunFolder(run, kind="train", outputs=ES_RUN_FILES)
    with sigterm_raises():
        if not resume:
            folder.open(fresh=True)
        else:
            if not (run / "state.pt").is_file():
                raise ConfigError(f"--resume {run}: no ES run state (state.pt) there")
            folder.acquire()
            try:
                folder.begin_resume(extra_finals=("final.zip", "final.json"),
                                    keep=("config.yaml", "state.pt", "evaluations.csv", "best.zip"))
            except BaseException:
                folder._abandon()
                raise
        with folder:
            model = _train_es_in(es, run, progress, resume, log)
            folder.finish([f for f in ES_RUN_FILES if (run / f).is_file()])
    return model


def _train_es_in(es: ESConfig, run: Path, progress: bool, resume: bool, log):
    from stable_baselines3 import PPO

    from csc_train.sb3.policy import check_checkpoint_file
    from csc_train.sb3.ppo import evaluate_model, save_model

    torch.set_num_threads(es.torch_threads)
    tree = es.model_dump(mode="json")  # a resume may have raised iterations: the config as run
    tree["source_dir"] = str(Path(es.source_dir).resolve())
    with atomic_write(run / "config.yaml") as fh:
        yaml.safe_dump({"es": tree}, fh, sort_keys=False)
    init = es.init_path()
    check_checkpoint_file(init)
    cfg = es.load_env_config()
    model = PPO.load(str(init), device="cpu")
    init_size = int(model.observation_space.shape[0])
    if es.add_inputs:  # new inputs with zero weights: the centre starts as the checkpoint flies
        widen_observation(model, es.add_inputs, widened_space(cfg, model, es.add_inputs))
    pol = SB3Policy(model, name="es")
    if pol.chunk:
        raise ConfigError(f"es config: init: {es.init} is an action-chunking checkpoint; ES "
                          "searches a next-action actor")
    observation = pol.observation_settings(cfg)
    added = pol.obs_size - init_size
    actor = PopulationActor(model.policy, es.layers, added=added)
    theta = actor.theta()
    opt = Adam(actor.size, es.learning_rate)
    state = {"iteration": 0, "missions": 0, "wall_time_s": 0.0, "best_f2": None,
             "best_iteration": -1, "rows": []}
    if resume:
        saved = torch.load(run / "state.pt", weights_only=False)
        if saved["size"] != actor.size:
            raise ConfigError(f"--resume {run}: state.pt holds {saved['size']} parameters, the "
                              f"actor {actor.size} (another init or layers)")
        theta, opt.m, opt.v, opt.t = saved["theta"], saved["m"], saved["v"], saved["t"]
        state.update(saved["state"])
        log(f"es: resuming {run} at iteration {state['iteration']}")
    eval_seeds = es.eval.world_seeds
    n_agents = cfg.n_agents

    def evaluate(it: int, train_f2: float, step_norm: float) -> None:
        actor.write(theta)
        ev = evaluate_model(model, cfg, eval_seeds) if eval_seeds else None
        row = {"iteration": it, "missions": state["missions"],
               "agent_steps": state["missions"] * n_agents * cfg.mission.n_steps,
               "wall_time_s": round(state["wall_time_s"], 1), "train_f2_mean": train_f2,
               "eval_f2_mean": ev["f2_mean"] if ev else "", "eval_f2_sd": ev["f2_sd"] if ev else "",
               "step_norm": step_norm}
        state["rows"].append(row)
        if ev is not None and (state["best_f2"] is None or ev["f2_mean"] > state["best_f2"]):
            state["best_f2"], state["best_iteration"] = ev["f2_mean"], it
            save_model(model, run / "best.zip")
        write_text(run / "evaluations.csv", csv_text(state["rows"], ES_CURVE_COLUMNS))
        with atomic_write(run / "state.pt", "wb") as fh:
            torch.save({"theta": theta, "m": opt.m, "v": opt.v, "t": opt.t, "size": actor.size,
                        "state": state}, fh)
        if progress:
            log(f"es iteration {it}: train f2 {100 * train_f2:.2f}"
                + (f", held-out f2 {100 * ev['f2_mean']:.2f}" if ev else "")
                + f" ({state['wall_time_s']:.0f} s)")

    if state["iteration"] == 0 and not state["rows"]:
        evaluate(0, float("nan"), 0.0)
    start = state["iteration"] + 1
    bar = tqdm(range(start, es.iterations + 1), desc="es", unit="it", disable=not progress,
               initial=start - 1, total=es.iterations, leave=False)
    f_mean, step_norm = float("nan"), 0.0
    for it in bar:
        t0 = time.perf_counter()
        eps = _directions(es.seed, it, es.pairs, actor.size)
        pairs = [episode_seeds(es.seed, it, j) for j in range(es.worlds)]
        members = torch.cat([theta + es.sigma * eps, theta - es.sigma * eps])
        f = fly_population(cfg, observation, actor, members, [w for w, _ in pairs],
                           [s for _, s in pairs]).mean(1)
        opt.lr = es.lr_at(it)
        step = opt.step(es_gradient(f[:es.pairs], f[es.pairs:], eps, es.sigma))
        theta = theta + step
        f_mean, step_norm = float(f.mean()), float(step.norm())
        state["iteration"] = it
        state["missions"] += len(members) * es.worlds
        state["wall_time_s"] += time.perf_counter() - t0
        bar.set_postfix(f2=f"{100 * f_mean:.2f}")
        if it % es.eval.every == 0 or it == es.iterations:
            evaluate(it, f_mean, step_norm)
    bar.close()
    actor.write(theta)
    save_model(model, run / "final.zip")
    write_json(run / "final.json", {"config": es.model_dump(mode="json"), "init": str(init),
                                    "parameters": actor.size, "iterations": state["iteration"],
                                    "missions": state["missions"],
                                    "wall_time_s": round(state["wall_time_s"], 1),
                                    "best_iteration": state["best_iteration"],
                                    "best_eval_f2": state["best_f2"],
                                    "evaluations": state["rows"]})
    model.csc_run_dir = run
    return model
