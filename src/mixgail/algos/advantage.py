"""Generalised advantage estimation (GAE(lambda)), a pure time-major numpy function."""

from __future__ import annotations

import numpy as np

from mixgail.errors import MixgailError


def gae(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """GAE(lambda) advantages and lambda-returns for one reward term / critic head.

    All inputs are time-major ``(T, B)`` numpy arrays (T steps of B envs):

    Args:
        rewards: r_t.
        values: V(obs[t]).
        next_values: V(next_obs[t]), i.e. V(obs[t + 1]), or V(final_obs) when the episode
            ended at step t (the rollout already substitutes the final observation).
        terminated: the episode reached a terminal state at t: no bootstrap (V = 0 after it).
        truncated: the episode was cut at t (time limit): bootstrap from ``next_values[t]``.
        gamma: discount.
        lam: GAE lambda (1: Monte-Carlo returns with bootstrap; 0: one-step TD).

    Returns:
        advantages (T, B) float32 and returns = advantages + values (T, B) float32, the
        regression target of the critic head.

    The recursion, with ended = terminated | truncated,

        delta_t = r_t + gamma * (1 - terminated_t) * next_values_t - values_t
        A_t     = delta_t + gamma * lam * (1 - ended_t) * A_{t+1},     A_T = 0,

    never accumulates across an episode boundary: after an end the next row of the batch
    belongs to a new episode. The last row needs no A_T because ``next_values[T - 1]``
    already bootstraps the unfinished episodes.
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    shape = rewards.shape
    if rewards.ndim != 2:
        raise MixgailError(f"gae expects time-major (T, B) arrays, got rewards of shape {shape}")
    arrays = {"values": values, "next_values": next_values, "terminated": terminated,
              "truncated": truncated}
    for name, arr in arrays.items():
        if np.shape(arr) != shape:
            raise MixgailError(f"gae: {name} has shape {np.shape(arr)}, rewards have {shape}")
    values = np.asarray(values, dtype=np.float64)
    next_values = np.asarray(next_values, dtype=np.float64)
    not_terminal = 1.0 - np.asarray(terminated, dtype=np.float64)
    not_ended = 1.0 - np.asarray(np.asarray(terminated, bool) | np.asarray(truncated, bool),
                                 dtype=np.float64)

    deltas = rewards + gamma * not_terminal * next_values - values
    decay = gamma * lam * not_ended
    advantages = np.empty(shape, dtype=np.float64)
    running = np.zeros(shape[1], dtype=np.float64)
    # A backward loop over T with vector ops over B: T is 64-2048, so this costs well under a
    # millisecond per head and stays readable.
    for t in range(shape[0] - 1, -1, -1):
        running = deltas[t] + decay[t] * running
        advantages[t] = running
    returns = advantages + values
    return advantages.astype(np.float32), returns.astype(np.float32)


def discounted_returns(
    rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray, gamma: float
) -> np.ndarray:
    """Discounted reward-to-go within each episode (T, B), without any bootstrap.

    Equivalent to :func:`gae` with zero values and lam = 1; useful for tests and diagnostics.
    """
    zeros = np.zeros(np.shape(rewards))
    _, returns = gae(rewards, zeros, zeros, terminated, truncated, gamma, 1.0)
    return returns
