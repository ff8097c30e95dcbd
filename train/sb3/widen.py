"""Give a trained network observation parts it was not trained on, without changing what it does.

The optional parts of the flat observation (``env.obs_last_turn``, ``env.obs_teammates``,
``env.obs_evidence``, :mod:`csc_env.envs.observation`) are appended after the parts every policy
sees, in that order. A checkpoint
trained without them can therefore be widened: every ``Linear`` layer that reads the observation
gets new input columns, all zero, so on the wider observation the network computes exactly what
it computed on the narrower one, and a search or a fine-tune that starts from it can learn to use
the new inputs (``add_inputs`` of an ES config, ``docs/rl.md``).

A discrete head can likewise get finer turn rates (:func:`widen_actions`, ``widen_actions`` of a
bc config): the old rates keep their rows, the new ones in between start below their
neighbours, so the widened network flies as before until a fit on finer labels moves them; and
its hidden layers can get more units (:func:`widen_hidden`, ``widen_layers``), read with weight
zero by the layers above.
"""

from __future__ import annotations

from typing import Mapping

import torch
from gymnasium import spaces
from stable_baselines3.common.distributions import CategoricalDistribution

from csc_env.config import ConfigError
from csc_env.config.limits import env_observation_size
from csc_env.envs.csc_v0 import CSCParallelEnv
from csc_env.envs.settings import OPTIONAL_OBSERVATION_PARTS, observation_fields, observation_record
from csc_train.sb3.networks import SharedTrunk

__all__ = ["widen_actions", "widen_hidden", "widen_observation", "widened_space"]


def widen_observation(model, add: Mapping[str, object], observation_space) -> bool:
    """Widen ``model`` (an SB3 algorithm with a flat ``Box`` observation) to the observation of
    its record ``model.csc_observation`` with the fields ``add`` set; in place.

    Args:
        model: the loaded checkpoint (its ``csc_observation`` names what it was trained on).
        add: optional observation fields to set (``obs_last_turn: true``, ``obs_teammates: n``,
            ``obs_evidence: true``); a field may only add inputs (turn a part on, or raise the
            number of teammates), after every part the checkpoint has on.
        observation_space: the env's observation space for the widened fields (its bounds go
            into the model, so a later ``PPO.load`` builds the same network).

    Returns:
        Whether the network changed (``False`` when ``add`` asks for what it already has).

    Raises:
        ConfigError: an unknown field, a field that would remove inputs or add them before a
            part the checkpoint has on, a checkpoint without an
            observation record or with a ``Dict`` observation, or a space of another size.
    """
    record = getattr(model, "csc_observation", None)
    if record is None:
        raise ConfigError("add_inputs: the checkpoint records no observation settings "
                          "(csc_observation), so the inputs it reads are unknown")
    old = observation_fields(record)
    for key, value in add.items():
        if key not in OPTIONAL_OBSERVATION_PARTS:
            raise ConfigError(f"add_inputs: {key!r} is not an observation part that can be added "
                              f"(one of {', '.join(OPTIONAL_OBSERVATION_PARTS)})")
    new = observation_fields({**old, **add})
    for key in OPTIONAL_OBSERVATION_PARTS:
        if new[key] < old[key]:
            raise ConfigError(f"add_inputs: {key}={new[key]} would remove inputs the checkpoint "
                              f"was trained with ({key}={old[key]})")
    # the new inputs go after the old ones: no part may grow before one the checkpoint has on
    on = [i for i, key in enumerate(OPTIONAL_OBSERVATION_PARTS) if old[key]]
    for i, key in enumerate(OPTIONAL_OBSERVATION_PARTS):
        if new[key] > old[key] and on and i < on[-1]:
            raise ConfigError(f"add_inputs: {key} comes before {OPTIONAL_OBSERVATION_PARTS[on[-1]]} "
                              "in the observation, which the checkpoint already reads; its inputs "
                              "cannot be appended")
    if new == old:
        return False
    n_old, n_new = env_observation_size(old), env_observation_size(new)
    if tuple(model.observation_space.shape) != (n_old,):
        raise ConfigError(f"add_inputs: the checkpoint's observation space "
                          f"{model.observation_space} is not the flat Box of {n_old} floats its "
                          "record gives (a Dict observation cannot be widened)")
    if tuple(observation_space.shape) != (n_new,):
        raise ConfigError(f"add_inputs: the env gives observations of shape "
                          f"{observation_space.shape}, the widened record {n_new} floats")
    policy = model.policy
    readers = [(name, mod) for name, mod in policy.named_modules()
               if isinstance(mod, torch.nn.Linear) and mod.in_features == n_old]
    if not readers:
        raise ConfigError(f"add_inputs: no Linear layer of the network reads the {n_old} "
                          "observation floats")
    for name, mod in readers:
        wide = torch.nn.Linear(n_new, mod.out_features, bias=mod.bias is not None,
                               dtype=mod.weight.dtype)
        with torch.no_grad():
            wide.weight.zero_()
            wide.weight[:, :n_old] = mod.weight
            if mod.bias is not None:
                wide.bias.copy_(mod.bias)
        parent_name, _, attr = name.rpartition(".")
        setattr(policy.get_submodule(parent_name) if parent_name else policy, attr, wide)
    _rebuild_optimizer(policy)
    model.observation_space = observation_space
    policy.observation_space = observation_space
    for ext in ("features_extractor", "pi_features_extractor", "vf_features_extractor"):
        mod = getattr(policy, ext, None)
        if mod is not None:
            mod._observation_space = observation_space
    model.csc_observation = observation_record(new)
    return True


def _rebuild_optimizer(policy) -> None:
    """The optimiser held the replaced layers' parameters: rebuild it on the policy's own, at
    the same learning rate."""
    lr = policy.optimizer.param_groups[0]["lr"]
    policy.optimizer = policy.optimizer_class(policy.parameters(), lr=lr, **policy.optimizer_kwargs)


def widened_space(cfg, model, add: Mapping[str, object]):
    """The env's observation space for ``model``'s recorded observation with ``add`` set, on the
    missions of ``cfg`` (the bounds the widened checkpoint keeps)."""
    fields = {**observation_fields(model.csc_observation), **dict(add)}
    env = CSCParallelEnv(cfg, overrides={f"env.{k}": v for k, v in fields.items()})
    return env.observation_space(env.possible_agents[0])


def widen_actions(model, n: int, margin: float = 1.0) -> bool:
    """Give ``model`` (an SB3 algorithm with a ``Discrete(m)`` head) ``n`` evenly spaced turn
    rates instead of ``m``, without changing what it flies; in place.

    The ``m`` rates must be among the ``n`` (``(n - 1)`` a multiple of ``(m - 1)``: 5 -> 9 adds
    the rates half-way between greedy's five). Old rate ``j`` is new rate ``j (n - 1) / (m - 1)``
    and keeps its row of the action layer; a rate between two old ones gets their rows
    interpolated linearly, less ``margin`` in its bias. Its logit is then below the larger of
    its two neighbours' on every observation, so the deterministic action (the largest logit)
    and every mission stay exactly as they were, and a fit on finer labels can raise it.

    Returns:
        Whether the network changed (``False`` when it already has ``n`` rates).

    Raises:
        ConfigError: a head that is not ``Discrete`` (continuous or chunked), ``n`` rates that do
            not contain the ``m`` old ones, or ``margin <= 0``.
    """
    space = model.action_space
    if not isinstance(space, spaces.Discrete):
        raise ConfigError(f"widen_actions: the checkpoint's action space {space} is not Discrete "
                          "(a continuous or chunked head has no turn rates to add)")
    m, n = int(space.n), int(n)
    if n == m:
        return False
    if m < 2 or n < m or (n - 1) % (m - 1):
        raise ConfigError(f"widen_actions: {n} evenly spaced turn rates do not contain the "
                          f"checkpoint's {m} (n - 1 must be a multiple of {m - 1}, n > {m})")
    if not margin > 0:
        raise ConfigError(f"widen_actions: margin must be > 0, got {margin}")
    policy = model.policy
    old = policy.action_net
    r = (n - 1) // (m - 1)
    wide = torch.nn.Linear(old.in_features, n, dtype=old.weight.dtype)
    with torch.no_grad():
        for i in range(n):
            j, t = divmod(i, r)
            if t == 0:
                wide.weight[i] = old.weight[j]
                wide.bias[i] = old.bias[j]
            else:
                w = t / r
                wide.weight[i] = (1 - w) * old.weight[j] + w * old.weight[j + 1]
                wide.bias[i] = (1 - w) * old.bias[j] + w * old.bias[j + 1] - margin
    policy.action_net = wide
    new_space = spaces.Discrete(n)
    policy.action_dist = CategoricalDistribution(n)
    policy.action_space = new_space
    model.action_space = new_space
    _rebuild_optimizer(policy)
    return True


def widen_hidden(model, layers, seed: int = 0) -> bool:
    """Give ``model`` (an SB3 PPO with a :class:`~csc_train.sb3.networks.SharedTrunk` and
    ``net_arch = {"pi": rest, "vf": rest}``, as ``csc train`` builds it) hidden layers of widths
    ``layers`` (the trunk's, then the actor's and critic's), none narrower than today's, without
    changing what it computes; in place.

    Every old weight and bias keeps its place. A new unit reads the layer below with weights of
    the policy's own initialisation (orthogonal, seeded by ``seed``), and every layer above reads
    it with weight zero, so the widened actor and critic give exactly the old outputs and a fit
    can put the new units to use from its first step (their outgoing weights get a gradient).

    Returns:
        Whether the network changed (``False`` when it already has these widths).

    Raises:
        ConfigError: a network of another build, a different number of layers, or a layer
            that would get narrower.
    """
    kw = dict(getattr(model, "policy_kwargs", {}) or {})
    trunk = list((kw.get("features_extractor_kwargs") or {}).get("layers") or [])
    arch = kw.get("net_arch")
    if (kw.get("features_extractor_class") is not SharedTrunk or not trunk
            or not isinstance(arch, dict) or list(arch.get("pi", [])) != list(arch.get("vf", []))):
        raise ConfigError("widen_hidden: the checkpoint is not the network csc train builds with "
                          "ppo.shared_trunk >= 1 (a shared trunk, then equal actor and critic layers)")
    old = trunk + list(arch["pi"])
    new = [int(n) for n in layers]
    if len(new) != len(old):
        raise ConfigError(f"widen_hidden: {len(new)} widths {new} for a network of {len(old)} "
                          f"hidden layers {old}")
    if any(n < o for n, o in zip(new, old)):
        raise ConfigError(f"widen_hidden: widths {new} would narrow the layers {old}")
    if new == old:
        return False
    kw["features_extractor_kwargs"] = {**kw["features_extractor_kwargs"], "layers": new[:len(trunk)]}
    kw["net_arch"] = {"pi": new[len(trunk):], "vf": new[len(trunk):]}
    policy = model.policy
    with torch.random.fork_rng():  # the new units' weights, without touching the caller's stream
        torch.manual_seed(int(seed))
        wide = policy.__class__(policy.observation_space, policy.action_space, model.lr_schedule,
                                **kw)
    state = wide.state_dict()
    with torch.no_grad():
        for key, value in policy.state_dict().items():
            target = state[key]
            if target.shape == value.shape:
                target.copy_(value)
                continue
            if value.dim() == 2:  # a Linear weight (out, in): the new inputs are read with 0
                target[:, value.shape[1]:] = 0.0
                target[:value.shape[0], :value.shape[1]] = value
            else:  # a bias: the new units keep theirs
                target[:value.shape[0]] = value
    wide.load_state_dict(state)
    wide.set_training_mode(policy.training)
    model.policy = wide
    model.policy_kwargs = kw
    return True
