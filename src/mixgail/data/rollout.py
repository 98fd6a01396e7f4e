"""Rollouts on vector envs: the only place in the library where ``env.step`` is called.

Conventions (docs/DESIGN.md): same-step autoreset, so when sub-env i ends at step t the
returned ``obs[i]`` already starts the next episode and ``info["final_obs"][i]`` holds the last
observation (a dense (B, D) array in the native batched envs, an object array in Gymnasium's
SyncVectorEnv), with the mask ``info["_final_obs"]``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mixgail.data.buffer import RolloutBatch
from mixgail.errors import MixgailError
from mixgail.nets.policy import ActionScaler, Policy

Driver = Callable[[np.ndarray], np.ndarray]
"""A non-policy driver: raw observations (B, D) -> env-scale actions (B, A) (clipped later).

Scripted drivers, noisy experts and replayed actions go through :func:`collect_rollout` with
one of these; a :class:`Policy` without a driver samples from its Gaussian instead.
"""


@dataclass
class RolloutState:
    """What a rollout carries over to the next call: the current observations and the
    running return / length of each sub-env's unfinished episode.

    Build it with :meth:`start`, which resets the env.
    """

    obs: np.ndarray
    """(B, D) float32: the observations the next step acts on."""
    episode_return: np.ndarray
    """(B,) float64: true return so far of each sub-env's current episode."""
    episode_length: np.ndarray
    """(B,) int64: steps so far of each sub-env's current episode."""
    generator: torch.Generator | None = None
    """torch RNG for policy sampling (None: torch's global RNG)."""
    env_steps: int = 0
    """Total env steps (summed over sub-envs) collected with this state."""
    info: dict[str, Any] | None = None
    """The vector info that came with ``obs`` (from the reset or the last step); read only by
    rollouts that record ``info_keys`` (not part of trainer checkpoints)."""

    @classmethod
    def start(
        cls,
        env: gym.vector.VectorEnv,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> RolloutState:
        """Reset ``env`` (sub-env i seeded with ``seed + i``) and start counting episodes."""
        obs, info = env.reset(seed=seed)
        num_envs = env.num_envs
        if seed is not None and generator is None:
            generator = torch.Generator().manual_seed(int(seed))
        return cls(
            obs=np.asarray(obs, dtype=np.float32),
            episode_return=np.zeros(num_envs, np.float64),
            episode_length=np.zeros(num_envs, np.int64),
            generator=generator,
            info=info,
        )


def _info_column(info: dict[str, Any] | None, key: str, num_envs: int) -> np.ndarray:
    """(B,) float64 values of a per-env scalar info entry; NaN where absent or masked out."""
    out = np.full(num_envs, np.nan)
    if not isinstance(info, dict) or key not in info:
        return out
    values = np.asarray(info[key])
    if values.shape != (num_envs,) or values.dtype.kind not in "biuf":
        return out
    mask = np.asarray(info.get(f"_{key}", np.ones(num_envs, bool)), dtype=bool)
    out[mask] = values[mask]
    return out


def _final_obs(info: dict[str, Any], ended: np.ndarray, obs_dim: int) -> np.ndarray:
    """The final observations (K, D) of the sub-envs flagged in ``ended`` (B,), in order."""
    if "final_obs" not in info:
        raise MixgailError(
            "an episode ended but the env reported no info['final_obs']; "
            "mixgail needs a vector env with same-step autoreset (use make_vec_env)"
        )
    final = info["final_obs"]
    idx = np.flatnonzero(ended)
    if isinstance(final, np.ndarray) and final.dtype != object:
        return np.asarray(final[idx], dtype=np.float32).reshape(len(idx), obs_dim)
    # Gymnasium's SyncVectorEnv: an object array holding None for envs that did not end.
    return np.stack([np.asarray(final[i], dtype=np.float32).reshape(obs_dim) for i in idx])


def _final_info_rows(info: dict[str, Any], ended: np.ndarray) -> list[dict[str, float]]:
    """Numeric scalar entries of ``info["final_info"]`` for each ended sub-env, in order."""
    final_info = info.get("final_info")
    idx = np.flatnonzero(ended)
    rows: list[dict[str, float]] = [{} for _ in idx]
    if not isinstance(final_info, dict):
        return rows
    for key, values in final_info.items():
        if key.startswith("_"):
            continue
        values = np.asarray(values)
        if values.ndim != 1 or values.shape[0] != ended.shape[0] or values.dtype.kind not in "biuf":
            continue  # only per-env scalars aggregate into episode statistics
        mask = np.asarray(final_info.get(f"_{key}", np.ones_like(ended)), dtype=bool)
        for row, i in zip(rows, idx):
            if mask[i]:
                row[key] = float(values[i])
    return rows


def collect_rollout(
    env: gym.vector.VectorEnv,
    policy: Policy | None,
    num_steps: int,
    state: RolloutState,
    driver: Driver | None = None,
    update_normalizer: bool = True,
    info_keys: tuple[str, ...] = (),
) -> RolloutBatch:
    """Step ``env`` ``num_steps`` times (T) with all B sub-envs and return the batch.

    Args:
        env: a vector env with same-step autoreset (see :func:`mixgail.envs.make.make_vec_env`).
        policy: samples the actions (one batched forward pass per step) unless ``driver`` is
            given; its scaler maps actor-space samples to the env's bounds. May be None with a
            driver (the env's action space then defines the actor space).
        num_steps: T, steps per sub-env.
        state: carried across calls; updated in place (obs, running episode stats, env_steps).
        driver: optional non-policy action source (env-scale actions); log-probs are NaN then.
        update_normalizer: merge this rollout's observations into the policy's normaliser
            (skipped when the normaliser is frozen). The update happens once, *after* the
            rollout, so every action in the batch was taken with the same statistics; the
            stored ``log_probs`` therefore refer to the pre-update normaliser (recompute old
            log-probs with the current one before a policy step).
        info_keys: per-env scalar info entries to record step by step (``obs_info`` and
            ``step_info`` of the batch; dataset collection keeps the crash flag and progress).

    Returns:
        A :class:`RolloutBatch` with ``rewards["env"]`` the true reward.
    """
    if num_steps < 1:
        raise MixgailError(f"num_steps must be >= 1, got {num_steps}")
    if policy is None and driver is None:
        raise MixgailError("collect_rollout needs a policy or a driver")
    num_envs = env.num_envs
    obs_dim = int(np.prod(env.single_observation_space.shape))
    scaler = policy.scaler if policy is not None else ActionScaler.from_space(env.single_action_space)
    act_dim = scaler.low.shape[0]
    if state.obs.shape != (num_envs, obs_dim):
        raise MixgailError(
            f"rollout state holds obs of shape {state.obs.shape}, env gives ({num_envs}, {obs_dim})"
        )

    # Preallocated, time-major storage.
    obs_buf = np.empty((num_steps, num_envs, obs_dim), np.float32)
    next_obs_buf = np.empty((num_steps, num_envs, obs_dim), np.float32)
    actions_buf = np.empty((num_steps, num_envs, act_dim), np.float32)
    env_actions_buf = np.empty((num_steps, num_envs, act_dim), np.float32)
    log_probs_buf = np.full((num_steps, num_envs), np.nan, np.float32)
    noise_buf = np.empty((num_steps, num_envs, act_dim), np.float32) if driver is None else None
    rewards_buf = np.empty((num_steps, num_envs), np.float32)
    terminated_buf = np.empty((num_steps, num_envs), bool)
    truncated_buf = np.empty((num_steps, num_envs), bool)
    ep_returns: list[float] = []
    ep_lengths: list[int] = []
    ep_envs: list[int] = []
    ep_infos: list[dict[str, float]] = []
    obs_info = {k: np.full((num_steps, num_envs), np.nan) for k in info_keys}
    step_info = {k: np.full((num_steps, num_envs), np.nan) for k in info_keys}

    obs = state.obs
    for t in range(num_steps):
        obs_buf[t] = obs
        for key in info_keys:
            obs_info[key][t] = _info_column(state.info, key, num_envs)
        if driver is None:
            # Log-probs come from the noise after the loop: one batched call, not one per step.
            actions, noise_buf[t] = policy.sample_with_noise(obs, state.generator)  # type: ignore[union-attr,index]
            env_actions = scaler.to_env(actions)
        else:
            raw = np.asarray(driver(obs), dtype=np.float32).reshape(num_envs, act_dim)
            actions = scaler.to_actor(raw)
            env_actions = scaler.to_env(actions)
        actions_buf[t] = actions
        env_actions_buf[t] = env_actions

        next_obs, rewards, terminated, truncated, info = env.step(env_actions)
        next_obs = np.asarray(next_obs, dtype=np.float32)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        rewards_buf[t] = rewards
        terminated_buf[t] = terminated
        truncated_buf[t] = truncated
        next_obs_buf[t] = next_obs

        state.episode_return += rewards
        state.episode_length += 1
        ended = terminated | truncated
        for key in info_keys:
            # Same-step autoreset: an ended sub-env's info is its reset's, its step's is final_info.
            step_info[key][t] = np.where(
                ended, _info_column(info.get("final_info"), key, num_envs), _info_column(info, key, num_envs)
            )
        state.info = info
        if ended.any():
            idx = np.flatnonzero(ended)
            # Bootstrap target: the episode's last observation, not the next episode's first.
            next_obs_buf[t, idx] = _final_obs(info, ended, obs_dim)
            ep_returns.extend(state.episode_return[idx].tolist())
            ep_lengths.extend(state.episode_length[idx].tolist())
            ep_envs.extend(idx.tolist())
            ep_infos.extend(_final_info_rows(info, ended))
            state.episode_return[idx] = 0.0
            state.episode_length[idx] = 0
        obs = next_obs

    state.obs = obs
    state.env_steps += num_steps * num_envs
    if noise_buf is not None:
        log_probs_buf[:] = policy.log_probs_of_noise(noise_buf)  # type: ignore[union-attr]
    if policy is not None and update_normalizer:
        policy.normalizer.update(obs_buf.reshape(-1, obs_dim))

    keys = sorted({k for row in ep_infos for k in row})
    episode_info = {k: np.array([row.get(k, np.nan) for row in ep_infos], np.float64) for k in keys}
    return RolloutBatch(
        obs=obs_buf,
        actions=actions_buf,
        env_actions=env_actions_buf,
        log_probs=log_probs_buf,
        rewards={"env": rewards_buf},
        terminated=terminated_buf,
        truncated=truncated_buf,
        next_obs=next_obs_buf,
        episode_returns=np.asarray(ep_returns, np.float64),
        episode_lengths=np.asarray(ep_lengths, np.int64),
        episode_env_index=np.asarray(ep_envs, np.int64),
        episode_info=episode_info,
        obs_info=obs_info,
        step_info=step_info,
    )
