"""The advantage decomposition A = A_D + eta * A_C (Algorithm 1 line 4) by hand."""

from __future__ import annotations

import numpy as np

from mixgail.algos.advantage import gae
from mixgail.trainers.common import combine_advantages


def test_two_critics_combined_against_a_hand_computation() -> None:
    # One env, a two-step episode that terminates at t=1; gamma 0.9, lambda 1.
    terminated = np.array([[False], [True]])
    truncated = np.zeros((2, 1), bool)
    # -log D term with a constant critic V_D = 1:
    #   t=1: delta = 2 - 1 = 1                      -> A_D = 1
    #   t=0: delta = 1 + 0.9 * 1 - 1 = 0.9          -> A_D = 0.9 + 0.9 * 1 = 1.8
    a_d, _ = gae(np.array([[1.0], [2.0]]), np.ones((2, 1)), np.ones((2, 1)), terminated, truncated, 0.9, 1.0)
    # CoR term with a constant critic V_C = 0.2:
    #   t=1: delta = 0.5 - 0.2 = 0.3                -> A_C = 0.3
    #   t=0: delta = 0.5 + 0.9 * 0.2 - 0.2 = 0.48   -> A_C = 0.48 + 0.9 * 0.3 = 0.75
    a_c, _ = gae(np.full((2, 1), 0.5), np.full((2, 1), 0.2), np.full((2, 1), 0.2), terminated, truncated, 0.9, 1.0)
    np.testing.assert_allclose(a_d[:, 0], [1.8, 1.0], rtol=1e-6)
    np.testing.assert_allclose(a_c[:, 0], [0.75, 0.3], rtol=1e-6)
    # eta = 0.5: A = A_D + 0.5 * A_C = [1.8 + 0.375, 1 + 0.15]
    combined = combine_advantages({"gail": a_d, "cor": a_c}, {"gail": 1.0, "cor": 0.5})
    np.testing.assert_allclose(combined[:, 0], [2.175, 1.15], rtol=1e-6)
    # GAIL: the CoR term is absent.
    np.testing.assert_allclose(combine_advantages({"gail": a_d}, {"gail": 1.0}), a_d)
