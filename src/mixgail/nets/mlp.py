"""Multi-layer perceptrons with orthogonal initialisation.

Orthogonal weights (gain sqrt(2) on hidden layers, a chosen gain on the output) and zero biases
are the initialisation that on-policy methods are tuned for (PPO/TRPO implementation studies);
a small output gain (0.01) for the actor mean keeps the initial policy near the centre of the
action range.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn


def mlp(
    in_dim: int,
    out_dim: int,
    hidden: Sequence[int] = (64, 64),
    activation: type[nn.Module] = nn.Tanh,
    out_gain: float = 1.0,
) -> nn.Sequential:
    """A fully connected network ``in_dim -> hidden... -> out_dim`` (linear output).

    Args:
        in_dim: input features D; the network maps (B, D) -> (B, out_dim).
        out_dim: output features.
        hidden: widths of the hidden layers (empty: a single linear layer).
        activation: module class applied after every hidden layer.
        out_gain: orthogonal-init gain of the output layer.
    """
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layer = nn.Linear(last, int(width))
        nn.init.orthogonal_(layer.weight, gain=float(torch.sqrt(torch.tensor(2.0))))
        nn.init.zeros_(layer.bias)
        layers += [layer, activation()]
        last = int(width)
    head = nn.Linear(last, out_dim)
    nn.init.orthogonal_(head.weight, gain=out_gain)
    nn.init.zeros_(head.bias)
    layers.append(head)
    return nn.Sequential(*layers)


def run_inline(net: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``net(x)`` for a network built by :func:`mlp`, calling the layers' functions directly:
    (B, in_dim) -> (B, out_dim), the same kernels on the same tensors, so the same bits.

    For the rollout's per-step forward pass on a handful of rows, where ``nn.Module.__call__``
    (hooks, ``forward`` lookup) costs about as much as the arithmetic: a controller pays it at
    every env step (docs/scaling.md). Layers other than Linear and the activations of
    :data:`ACTIVATIONS` are called as modules.
    """
    for layer in net:
        kind = type(layer)
        if kind is nn.Linear:
            x = F.linear(x, layer.weight, layer.bias)
        elif kind is nn.Tanh:
            x = torch.tanh(x)
        elif kind is nn.ReLU and not layer.inplace:
            x = torch.relu(x)
        elif kind is nn.ELU and not layer.inplace:
            x = F.elu(x, layer.alpha)
        else:
            x = layer(x)
    return x


ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}
"""Activation names accepted in configs and stored in checkpoints."""


def activation_by_name(name: str) -> type[nn.Module]:
    """Look up an activation class by its config name (``tanh``, ``relu``, ``elu``)."""
    from mixgail.errors import MixgailError

    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise MixgailError(
            f"unknown activation {name!r}; choose one of {', '.join(ACTIVATIONS)}"
        ) from None
