"""Network pieces for the PPO policy: a trunk of hidden layers shared by actor and critic.

SB3's ``MlpPolicy`` gives the actor and the critic separate MLPs, so the widest matrix
(observation size 1834 x first hidden layer) is multiplied twice per agent-step. With
``ppo.shared_trunk: k`` the first ``k`` hidden layers form the features extractor, shared by
both heads (``share_features_extractor=True``), which halves that cost during rollouts.
"""

from __future__ import annotations

from typing import Sequence

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["SharedTrunk", "policy_kwargs"]


class SharedTrunk(BaseFeaturesExtractor):
    """``x -> act(W_k ... act(W_1 x))``: the hidden layers shared by actor and critic.

    Args:
        observation_space: flat ``Box`` observations.
        layers: widths of the shared hidden layers.
        activation: ``"tanh"`` or ``"relu"``.
    """

    def __init__(self, observation_space: spaces.Box, layers: Sequence[int] = (64,),
                 activation: str = "tanh"):
        layers = [int(n) for n in layers]
        super().__init__(observation_space, features_dim=layers[-1])
        act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[activation]
        mods, n_in = [], int(observation_space.shape[0])
        for n in layers:
            mods += [torch.nn.Linear(n_in, n), act()]
            n_in = n
        self.net = torch.nn.Sequential(*mods)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.net(observations)


def policy_kwargs(net_arch: Sequence[int], activation: str, log_std_init: float,
                  shared_trunk: int) -> dict:
    """``policy_kwargs`` of ``PPO("MlpPolicy", ...)`` for the given layers and sharing."""
    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[activation]
    kw = {"activation_fn": act, "log_std_init": float(log_std_init)}
    arch = [int(n) for n in net_arch]
    if shared_trunk <= 0:
        kw["net_arch"] = arch
        return kw
    kw["features_extractor_class"] = SharedTrunk
    kw["features_extractor_kwargs"] = {"layers": arch[:shared_trunk], "activation": activation}
    kw["share_features_extractor"] = True
    rest = arch[shared_trunk:]
    kw["net_arch"] = {"pi": rest, "vf": rest}
    return kw
