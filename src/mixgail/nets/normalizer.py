"""Running observation normalisation (mean / variance over everything seen so far)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn


class RunningNormalizer(nn.Module):
    """Standardises inputs with running statistics: ``clip((x - mean) / sqrt(var + eps))``.

    The statistics live in buffers (``mean``, ``var``: float64 of ``shape``; ``count``: float64
    scalar) so that they travel with ``state_dict()`` and therefore with every checkpoint.
    :meth:`update` merges a batch with Chan et al.'s parallel form of Welford's algorithm,
    which is exact (the result equals numpy's mean/var over all rows seen) and numerically
    stable for long runs. ``frozen`` stops :meth:`update` (evaluation, imitation from a fixed
    expert normaliser); it is saved in the state dict as extra state.

    Before the first update, mean = 0 and var = 1, so the normaliser is the identity (up to
    the clip).
    """

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, shape: int | Sequence[int], clip: float = 10.0, eps: float = 1e-8) -> None:
        super().__init__()
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.shape = shape
        self.clip = float(clip)
        self.eps = float(eps)
        self.frozen = False
        self.register_buffer("mean", torch.zeros(shape, dtype=torch.float64))
        self.register_buffer("var", torch.ones(shape, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor | np.ndarray) -> None:
        """Merge a batch ``x`` of shape (N, *shape) into the statistics (no-op when frozen)."""
        if self.frozen:
            return
        x = torch.as_tensor(x, dtype=torch.float64).reshape(-1, *self.shape)
        n = x.shape[0]
        if n == 0:
            return
        batch_mean = x.mean(dim=0)
        batch_var = x.var(dim=0, unbiased=False)
        total = self.count + n
        delta = batch_mean - self.mean
        # Chan et al. (1979): M2 = M2_a + M2_b + delta^2 * n_a * n_b / n.
        m2 = self.var * self.count + batch_var * n + delta.square() * self.count * n / total
        self.mean.add_(delta * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalise ``x`` (..., *shape) -> same shape and dtype as ``x``."""
        mean, std = self._moments(x.dtype)
        return torch.clamp((x - mean) / std, -self.clip, self.clip)

    def _moments(self, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
        """``mean`` and ``sqrt(var + eps)`` as ``dtype``, computed once per change of the
        statistics: a rollout normalises one small batch per env step, and these are four of
        the tensor ops its controller pays for at every step (docs/scaling.md). The key holds each buffer's
        identity, storage and in-place version counter, so an update, a ``load_state_dict``
        or any in-place edit or reassignment of a buffer recomputes them; the values are the
        same ops on the same inputs, so the result is bit for bit the uncached one."""
        key = (dtype, self.eps, id(self.mean), self.mean.data_ptr(), self.mean._version,
               id(self.var), self.var.data_ptr(), self.var._version)
        cached = self.__dict__.get("_moments_cache")
        if cached is not None and cached[0] == key:
            return cached[1], cached[2]
        # Outside inference mode, so the cached tensors may also enter autograd-recorded ops.
        with torch.inference_mode(False), torch.no_grad():
            mean = self.mean.to(dtype)
            std = torch.sqrt(self.var + self.eps).to(dtype)
        self.__dict__["_moments_cache"] = (key, mean, std)
        return mean, std

    def get_extra_state(self) -> dict:
        return {"frozen": bool(self.frozen), "clip": self.clip, "eps": self.eps}

    def set_extra_state(self, state: dict) -> None:
        self.frozen = bool(state.get("frozen", False))
        self.clip = float(state.get("clip", self.clip))
        self.eps = float(state.get("eps", self.eps))

    def extra_repr(self) -> str:
        return f"shape={self.shape}, clip={self.clip}, frozen={self.frozen}"


class ReturnScaler(nn.Module):
    """Scales rewards by the running standard deviation of the discounted return.

    Each sub-env keeps a running discounted return ``R <- gamma * R + r`` (reset at episode
    ends); the std of all R values seen so far (a :class:`RunningNormalizer` over scalars)
    divides the rewards. Rewards keep their sign and their zero (no mean subtraction), so a
    termination does not turn into a bonus or a penalty. This makes the critic's regression
    targets O(1) whatever the env's reward units, which the fixed grad-norm clip and learning
    rates assume.
    """

    running_return: torch.Tensor

    def __init__(self, num_envs: int, gamma: float, eps: float = 1e-8) -> None:
        super().__init__()
        self.gamma = float(gamma)
        self.eps = float(eps)
        self.stats = RunningNormalizer((), clip=float("inf"))
        self.register_buffer("running_return", torch.zeros(num_envs, dtype=torch.float64))

    @torch.no_grad()
    def scale(
        self, rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray
    ) -> np.ndarray:
        """Update the statistics with a (T, B) batch and return the scaled rewards (T, B)."""
        rewards64 = np.asarray(rewards, dtype=np.float64)
        ended = np.asarray(terminated, bool) | np.asarray(truncated, bool)
        running = self.running_return.numpy().copy()
        seen = np.empty_like(rewards64)
        for t in range(rewards64.shape[0]):
            running = self.gamma * running + rewards64[t]
            seen[t] = running
            running[ended[t]] = 0.0
        self.running_return.copy_(torch.from_numpy(running))
        self.stats.update(seen.reshape(-1))
        std = float(torch.sqrt(self.stats.var + self.eps))
        return (rewards64 / std).astype(np.float32)
