import numpy as np
import pytest

from mixgail.algos.advantage import discounted_returns, gae
from mixgail.errors import MixgailError

GAMMA, LAM = 0.9, 0.5


def col(*xs):
    """A (T, 1) column: one env."""
    return np.array(xs, dtype=np.float64)[:, None]


def test_constant_critic_reward_at_last_step_terminated():
    # V = 1 everywhere, reward 1 only at the last step, which terminates (no bootstrap):
    #   delta_2 = 1 + 0         - 1 =  0        A_2 = 0
    #   delta_1 = 0 + 0.9 * 1   - 1 = -0.1      A_1 = -0.1 + 0.45 * 0     = -0.1
    #   delta_0 = 0 + 0.9 * 1   - 1 = -0.1      A_0 = -0.1 + 0.45 * (-0.1) = -0.145
    # returns = A + V = [0.855, 0.9, 1.0]
    adv, ret = gae(col(0, 0, 1), col(1, 1, 1), col(1, 1, 1), col(0, 0, 1).astype(bool),
                   col(0, 0, 0).astype(bool), GAMMA, LAM)
    np.testing.assert_allclose(adv[:, 0], [-0.145, -0.1, 0.0], atol=1e-6)
    np.testing.assert_allclose(ret[:, 0], [0.855, 0.9, 1.0], atol=1e-6)


def test_truncation_bootstraps_from_the_final_observation():
    # Same, but the last step is truncated: it bootstraps from V(final_obs) = 1:
    #   delta_2 = 1 + 0.9 * 1 - 1 = 0.9        A_2 = 0.9
    #   A_1 = -0.1 + 0.45 * 0.9   = 0.305
    #   A_0 = -0.1 + 0.45 * 0.305 = 0.03725
    adv, ret = gae(col(0, 0, 1), col(1, 1, 1), col(1, 1, 1), col(0, 0, 0).astype(bool),
                   col(0, 0, 1).astype(bool), GAMMA, LAM)
    np.testing.assert_allclose(adv[:, 0], [0.03725, 0.305, 0.9], atol=1e-6)
    np.testing.assert_allclose(ret[:, 0], [1.03725, 1.305, 1.9], atol=1e-6)


def test_nothing_accumulates_across_episode_boundaries():
    # Episode 1 = steps 0-1 (terminated at 1), episode 2 = steps 2-3 (unfinished, V = 0).
    # With gamma = lam = 1 and V = 0, A_t is the reward-to-go within the episode:
    #   [1 + 2, 2, 10 + 20, 20]; the big rewards of episode 2 must not reach steps 0-1.
    rewards = col(1, 2, 10, 20)
    zeros = np.zeros_like(rewards)
    terminated = col(0, 1, 0, 0).astype(bool)
    adv, _ = gae(rewards, zeros, zeros, terminated, np.zeros_like(terminated), 1.0, 1.0)
    np.testing.assert_allclose(adv[:, 0], [3, 2, 30, 20])
    # and a truncation is a boundary too (its bootstrap is next_values, here 0)
    adv, _ = gae(rewards, zeros, zeros, np.zeros_like(terminated), terminated, 1.0, 1.0)
    np.testing.assert_allclose(adv[:, 0], [3, 2, 30, 20])


def test_envs_are_independent_columns():
    rng = np.random.default_rng(0)
    r, v, nv = rng.normal(size=(3, 6, 4))
    term = rng.random((6, 4)) < 0.2
    trunc = rng.random((6, 4)) < 0.2
    adv, ret = gae(r, v, nv, term, trunc, 0.99, 0.95)
    for b in range(4):
        a1, r1 = gae(r[:, b:b + 1], v[:, b:b + 1], nv[:, b:b + 1], term[:, b:b + 1],
                     trunc[:, b:b + 1], 0.99, 0.95)
        np.testing.assert_allclose(adv[:, b], a1[:, 0], rtol=1e-6)
        np.testing.assert_allclose(ret[:, b], r1[:, 0], rtol=1e-6)
    assert adv.dtype == np.float32 and adv.shape == (6, 4)


def test_lambda_zero_is_one_step_td_and_discounted_returns():
    r, v, nv = col(1, 2), col(0.5, 0.5), col(3, 4)
    no = np.zeros((2, 1), bool)
    adv, _ = gae(r, v, nv, no, no, 0.9, 0.0)
    np.testing.assert_allclose(adv[:, 0], [1 + 0.9 * 3 - 0.5, 2 + 0.9 * 4 - 0.5], rtol=1e-6)
    # reward-to-go with gamma 0.5 over one unfinished episode: 1 + 0.5 + 0.25, 1 + 0.5, 1
    none = np.zeros((3, 1), bool)
    np.testing.assert_allclose(discounted_returns(col(1, 1, 1), none, none, 0.5)[:, 0], [1.75, 1.5, 1.0])


def test_shape_mismatch_is_an_error():
    with pytest.raises(MixgailError, match="shape"):
        gae(np.zeros((3, 2)), np.zeros((3, 1)), np.zeros((3, 2)), np.zeros((3, 2), bool),
            np.zeros((3, 2), bool), 0.9, 0.9)
