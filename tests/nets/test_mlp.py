"""The MLP builder and its inline forward pass (the rollout's per-step path)."""

import pytest
import torch
from torch import nn

from mixgail.nets.mlp import ACTIVATIONS, mlp, run_inline


@pytest.mark.parametrize("name", sorted(ACTIVATIONS))
@pytest.mark.parametrize("rows", [1, 4, 37])
def test_run_inline_gives_the_modules_bits(name, rows):
    torch.manual_seed(0)
    net = mlp(29, 3, (64, 64), ACTIVATIONS[name], out_gain=0.5)
    for p in net.parameters():  # orthogonal init with zero biases: make the biases count too
        p.data.add_(0.1 * torch.randn_like(p))
    x = 3.0 * torch.randn(rows, 29)
    with torch.inference_mode():
        assert torch.equal(run_inline(net, x), net(x))


def test_run_inline_calls_other_layers_as_modules():
    net = nn.Sequential(nn.Linear(5, 8), nn.LayerNorm(8), nn.ReLU(inplace=True), nn.Linear(8, 2))
    x = torch.randn(6, 5)
    with torch.no_grad():
        assert torch.equal(run_inline(net, x), net(x))


def test_run_inline_follows_in_place_weight_updates():
    # TRPO and load_state_dict write parameters in place; the inline pass reads them at call time.
    net = mlp(4, 2, (8,))
    x = torch.randn(3, 4)
    with torch.no_grad():
        before = run_inline(net, x)
        net[0].weight.mul_(2.0)
        after = run_inline(net, x)
        assert not torch.equal(before, after)
        assert torch.equal(after, net(x))
