"""The ``cor`` reward term: the offset, and the absorbing state at terminations only."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from mixgail.rewards.constraint import ConstraintReward
from mixgail.rewards.cor_term import CorTerm, absorbing_cor


def test_absorbing_cor_is_the_kernel_ratio_of_the_absorbing_samples() -> None:
    never = np.zeros(100, dtype=bool)
    crashes = np.zeros(100, dtype=bool)
    crashes[[9, 19, 29, 39]] = True  # 4 episodes of 10 pairs ending in a crash
    assert absorbing_cor(never, crashes) == 0.0  # only the negatives terminate: a crash is all-negative
    assert absorbing_cor(crashes, never) == 1.0
    assert absorbing_cor(never, never) == 0.5  # no termination in the data: no information
    assert absorbing_cor(crashes, crashes) == 0.5
    # Shares f = n_term / (n + n_term): 1/201 for the expert, 4/104 for the negatives.
    one = np.zeros(200, dtype=bool)
    one[-1] = True
    f_e, f_n = 1 / 201, 4 / 104
    assert absorbing_cor(one, crashes) == pytest.approx(f_e / (f_e + f_n))


def _context(obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> SimpleNamespace:
    batch = SimpleNamespace(terminated=terminated, truncated=truncated)
    return SimpleNamespace(batch=batch, obs=torch.as_tensor(obs.reshape(-1, obs.shape[-1])))


def test_the_absorbing_value_is_added_at_terminations_and_not_at_truncations() -> None:
    rng = np.random.default_rng(0)
    cor = ConstraintReward(rng.normal(size=(50, 3)), rng.normal(1.0, size=(50, 3)))
    obs = rng.normal(size=(4, 2, 3)).astype(np.float32)  # (T, B, D)
    terminated = np.zeros((4, 2), dtype=bool)
    truncated = np.zeros((4, 2), dtype=bool)
    terminated[1, 0] = truncated[3, 1] = True
    ctx = _context(obs, terminated, truncated)

    plain, plain_stats = CorTerm(cor, 0.5).compute(ctx)
    absorbed, stats = CorTerm(cor, 0.5, absorbing=0.1, gamma=0.9).compute(ctx)

    np.testing.assert_allclose(plain, cor(obs.reshape(-1, 3)) - 0.5, atol=1e-6)
    expected = plain.copy()
    expected[2] += 0.9 * (0.1 - 0.5) / (1 - 0.9)  # flat index of (t=1, b=0): time-major
    np.testing.assert_allclose(absorbed, expected, atol=1e-5)
    assert stats["absorbing"] == 0.1 and "absorbing" not in plain_stats
    assert stats["mean"] == plain_stats["mean"]  # CoR itself is logged, not the term


def test_an_absorbing_state_at_the_offset_changes_nothing() -> None:
    rng = np.random.default_rng(1)
    cor = ConstraintReward(rng.normal(size=(20, 2)), rng.normal(size=(20, 2)))
    obs = rng.normal(size=(3, 2, 2)).astype(np.float32)
    terminated = np.ones((3, 2), dtype=bool)
    ctx = _context(obs, terminated, np.zeros_like(terminated))
    np.testing.assert_array_equal(CorTerm(cor, 0.5, absorbing=0.5).compute(ctx)[0], CorTerm(cor, 0.5).compute(ctx)[0])
