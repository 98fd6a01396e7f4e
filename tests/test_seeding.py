import random

import numpy as np
import torch

from mixgail.checkpoint import load_checkpoint, save_checkpoint
from mixgail.seeding import get_rng_state, seed_everything, set_rng_state


def draw():
    return random.random(), float(np.random.rand()), float(torch.rand(1))


def test_seed_everything_is_reproducible():
    seed_everything(5)
    a = draw()
    seed_everything(5)
    assert draw() == a


def test_rng_state_survives_a_weights_only_checkpoint(tmp_path):
    seed_everything(1)
    np.random.randn()  # leave a cached gaussian around
    save_checkpoint(tmp_path / "rng.pt", {"kind": "rng", "rng": get_rng_state()})
    expected = draw()
    seed_everything(99)
    set_rng_state(load_checkpoint(tmp_path / "rng.pt")["rng"])
    assert draw() == expected
