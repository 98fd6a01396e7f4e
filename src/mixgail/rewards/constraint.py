"""The constraint reward CoR(s, s_E, s_N) of MixGAIL (paper eq. 6, lost in the text extraction).

The paper builds CoR on CONGAN's constraint critic, whose triplet probability uses the
Student-t kernel of t-STE. ALGORITHM.md reconstructs it; this module implements that
reconstruction as the default and keeps the alternatives behind one argument (``form``).

On states standardised with the mean and std of s_E union s_N (fixed once, stored with the
run), with sharpness ``alpha = a > 0``::

    K_a(x, y) = (1 + ||x - y||^2 / a) ^ (-(a + 1) / 2)

Forms:

``"kernel-ratio"`` (default, reconstruction)
    CoR(s) = mean_e K(s, e) / (mean_e K(s, e) + mean_n K(s, n))
           = sigmoid(log mean_e K(s, e) - log mean_n K(s, n))
    Means, not sums, so the expert:negative ratio of the data does not bias it, and
    duplicating either set changes nothing. Cost linear in |s_E| + |s_N| per query.
``"pairwise"``
    CoR(s) = mean over sampled pairs (e, n) of K(s, e) / (K(s, e) + K(s, n)), CONGAN's
    triplet probability averaged over a fixed random pairing of the two sets (seeded).
``"nearest"``
    K(s, e*) / (K(s, e*) + K(s, n*)) with e*, n* the nearest expert and negative states.

All forms are evaluated as a sigmoid of a difference of log-kernels, so states far from all
data give a finite value (never 0/0).

Computation (``method="exact"``): brute force over every demonstration state, batched in
(query chunk x demo chunk) tiles so memory stays bounded (``max_tile_elements``). Squared
distances come from one GEMM per tile (||x||^2 + ||y||^2 - 2 x.y). For ``alpha = 1`` the
kernel is 1 / (1 + d^2): it cannot underflow for any finite d, so the means are summed in
linear space (one reciprocal per pair). For other alphas the log-kernels are reduced with a
streaming log-sum-exp. ``method="knn"`` / ``"auto"`` (sub-linear, issue 7) plug in here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from mixgail.errors import MixgailError

FORMS = ("kernel-ratio", "pairwise", "nearest")
METHODS = ("exact",)

ArrayLike = np.ndarray | torch.Tensor


def _as_tensor(x: ArrayLike, name: str, dtype: torch.dtype) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x)
    if t.ndim != 2:
        raise MixgailError(f"{name} must be a 2-D array (N, state_dim), got shape {tuple(t.shape)}")
    t = t.to(dtype)
    if not torch.isfinite(t).all():
        raise MixgailError(f"{name} contains NaN or inf")
    return t


def log_student_t_kernel(sq_dist: torch.Tensor, alpha: float) -> torch.Tensor:
    """log K_a from squared distances: -(a + 1) / 2 * log(1 + d^2 / a). Any shape."""
    return torch.log1p(sq_dist / alpha).mul_(-(alpha + 1.0) / 2.0)


class _DemoSet:
    """One standardised demonstration set laid out for tiled distance computation.

    Holds ``points (M, D)`` and their squared norms ``sq_norms (M,)``.
    """

    def __init__(self, points: torch.Tensor) -> None:
        self.points = points.contiguous()
        self.sq_norms = (points * points).sum(dim=1)

    def __len__(self) -> int:
        return self.points.shape[0]

    def sq_distances(self, queries: torch.Tensor, q_sq: torch.Tensor, start: int, stop: int) -> torch.Tensor:
        """Squared distances (Q, stop - start) between ``queries (Q, D)`` and points[start:stop]."""
        block = self.points[start:stop]
        # ||q||^2 + ||p||^2 - 2 q.p, one GEMM; clamp the tiny negatives that cancellation makes.
        d2 = torch.addmm(self.sq_norms[start:stop].unsqueeze(0), queries, block.T, beta=1.0, alpha=-2.0)
        return d2.add_(q_sq.unsqueeze(1)).clamp_min_(0.0)


class ConstraintReward:
    """CoR as a reusable object: holds the standardised demo states; call it on batches.

    Args:
        expert_states: ``(N_E, D)`` states of the expert demonstrations (s_E).
        negative_states: ``(N_N, D)`` states of the negative demonstrations (s_N).
        alpha: sharpness a > 0 of the Student-t kernel (larger: sharper switch; a -> inf tends
            to a Gaussian kernel).
        form: ``"kernel-ratio"`` (default), ``"pairwise"`` or ``"nearest"`` (see module doc).
        method: ``"exact"``.
        num_pairs: pairs sampled for ``form="pairwise"`` (default max(N_E, N_N)).
        seed: seed of the pairing for ``form="pairwise"``.
        dtype: computation dtype (float32 default; float64 for reference checks).
        max_tile_elements: upper bound on the (queries x demo states) tile held in memory.
        state_mean, state_std: ``(D,)`` standardisation to use instead of the union's
            statistics (e.g. to keep one standardisation across data sets).

    ``__call__(states (B, D)) -> (B,)`` CoR values in (0, 1), same array type as the input
    (NumPy in, NumPy out; a tensor in, a tensor out).
    """

    def __init__(
        self,
        expert_states: ArrayLike,
        negative_states: ArrayLike,
        alpha: float = 1.0,
        form: str = "kernel-ratio",
        method: str = "exact",
        num_pairs: int | None = None,
        seed: int = 0,
        dtype: torch.dtype = torch.float32,
        max_tile_elements: int = 1 << 22,
        state_mean: ArrayLike | None = None,
        state_std: ArrayLike | None = None,
    ) -> None:
        if not (isinstance(alpha, (int, float)) and math.isfinite(alpha) and alpha > 0):
            raise MixgailError(f"alpha must be a finite number > 0, got {alpha!r}")
        if form not in FORMS:
            raise MixgailError(f"unknown CoR form {form!r}; known forms: {', '.join(FORMS)}")
        if method not in METHODS:
            raise MixgailError(f"unknown CoR method {method!r}; known methods: {', '.join(METHODS)}")
        expert = _as_tensor(expert_states, "expert_states", torch.float64)
        negative = _as_tensor(negative_states, "negative_states", torch.float64)
        if len(expert) == 0 or len(negative) == 0:
            raise MixgailError("CoR needs at least one expert state and one negative state")
        if expert.shape[1] != negative.shape[1]:
            raise MixgailError(
                f"expert states have dimension {expert.shape[1]} but negative states have {negative.shape[1]}"
            )
        self.alpha = float(alpha)
        self.form = form
        self.method = method
        self.dtype = dtype
        self.max_tile_elements = int(max_tile_elements)
        # Standardise with the statistics of the union, fixed from here on (ALGORITHM.md).
        union = torch.cat([expert, negative])
        self.mean = union.mean(dim=0) if state_mean is None else torch.as_tensor(state_mean, dtype=torch.float64)
        std = union.std(dim=0, unbiased=False) if state_std is None else torch.as_tensor(state_std, dtype=torch.float64)
        self.std = std.clamp_min(1e-6)
        if self.mean.shape != (expert.shape[1],) or self.std.shape != (expert.shape[1],):
            raise MixgailError(f"state_mean and state_std must have shape ({expert.shape[1]},)")
        self.expert = _DemoSet(self._standardise(expert))
        self.negative = _DemoSet(self._standardise(negative))
        self.state_dim = expert.shape[1]
        self._pairs: tuple[torch.Tensor, torch.Tensor] | None = None
        if form == "pairwise":
            n = int(num_pairs or max(len(expert), len(negative)))
            gen = torch.Generator().manual_seed(int(seed))
            self._pairs = (
                torch.randint(len(expert), (n,), generator=gen),
                torch.randint(len(negative), (n,), generator=gen),
            )
        self.seed = int(seed)

    # ------------------------------------------------------------------ public API
    def __call__(self, states: ArrayLike) -> ArrayLike:
        is_numpy = not isinstance(states, torch.Tensor)
        x = _as_tensor(states, "states", torch.float64)
        if x.shape[1] != self.state_dim:
            raise MixgailError(f"states have dimension {x.shape[1]}, CoR was built for {self.state_dim}")
        with torch.no_grad():
            out = self._evaluate(self._standardise(x))
        return out.numpy() if is_numpy else out

    def log_means(self, states: ArrayLike) -> tuple[torch.Tensor, torch.Tensor]:
        """``(log mean_e K(s, e), log mean_n K(s, n))``, each (B,), on raw (unstandardised) states."""
        x = self._standardise(_as_tensor(states, "states", torch.float64))
        with torch.no_grad():
            return self._log_mean_kernel(x, self.expert), self._log_mean_kernel(x, self.negative)

    def state_dict(self) -> dict[str, Any]:
        """Plain tensors and numbers (loadable with ``torch.load(weights_only=True)``)."""
        return {
            "expert_states": self.expert.points * self.std.to(self.dtype) + self.mean.to(self.dtype),
            "negative_states": self.negative.points * self.std.to(self.dtype) + self.mean.to(self.dtype),
            "alpha": self.alpha,
            "form": self.form,
            "method": self.method,
            "seed": self.seed,
            "num_pairs": None if self._pairs is None else len(self._pairs[0]),
            "state_mean": self.mean,
            "state_std": self.std,
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> ConstraintReward:
        return cls(
            state["expert_states"],
            state["negative_states"],
            alpha=state["alpha"],
            form=state["form"],
            method=state["method"],
            num_pairs=state.get("num_pairs"),
            seed=state.get("seed", 0),
            state_mean=state.get("state_mean"),
            state_std=state.get("state_std"),
        )

    # ------------------------------------------------------------------ internals
    def _standardise(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.std).to(self.dtype)

    def _evaluate(self, x: torch.Tensor) -> torch.Tensor:
        if self.form == "kernel-ratio":
            log_e = self._log_mean_kernel(x, self.expert)
            log_n = self._log_mean_kernel(x, self.negative)
            return torch.sigmoid(log_e - log_n)
        if self.form == "nearest":
            d2_e = self._min_sq_distance(x, self.expert)
            d2_n = self._min_sq_distance(x, self.negative)
            return torch.sigmoid(log_student_t_kernel(d2_e, self.alpha) - log_student_t_kernel(d2_n, self.alpha))
        return self._pairwise(x)

    def _query_chunks(self, num_queries: int, block: int) -> range:
        return range(0, num_queries, max(1, self.max_tile_elements // max(block, 1)))

    def _log_mean_kernel(self, x: torch.Tensor, demos: _DemoSet) -> torch.Tensor:
        """log mean_j K(x_i, y_j) for each query: (Q,)."""
        m = len(demos)
        block = min(m, max(1024, self.max_tile_elements // 1024))
        q_sq = (x * x).sum(dim=1)
        out = torch.empty(len(x), dtype=torch.float64)
        linear = self.alpha == 1.0  # K = 1 / (1 + d^2): never underflows, sum it directly
        step = self._query_chunks(len(x), block).step
        for q0 in range(0, len(x), step):
            xq, sq = x[q0 : q0 + step], q_sq[q0 : q0 + step]
            if linear:
                total = torch.zeros(len(xq), dtype=torch.float64)
                for j0 in range(0, m, block):
                    d2 = demos.sq_distances(xq, sq, j0, min(m, j0 + block))
                    total += d2.add_(1.0).reciprocal_().sum(dim=1, dtype=torch.float64)
                out[q0 : q0 + step] = total.log() - math.log(m)
            else:
                run_max = torch.full((len(xq),), -math.inf, dtype=torch.float64)
                run_sum = torch.zeros(len(xq), dtype=torch.float64)
                for j0 in range(0, m, block):
                    logk = log_student_t_kernel(demos.sq_distances(xq, sq, j0, min(m, j0 + block)), self.alpha)
                    blk_max = logk.max(dim=1).values.to(torch.float64)
                    new_max = torch.maximum(run_max, blk_max)
                    run_sum = run_sum * torch.exp(run_max - new_max) + torch.exp(
                        logk - new_max.to(logk.dtype).unsqueeze(1)
                    ).sum(dim=1, dtype=torch.float64)
                    run_max = new_max
                out[q0 : q0 + step] = run_max + run_sum.log() - math.log(m)
        return out

    def _min_sq_distance(self, x: torch.Tensor, demos: _DemoSet) -> torch.Tensor:
        m = len(demos)
        block = min(m, max(1024, self.max_tile_elements // 1024))
        q_sq = (x * x).sum(dim=1)
        out = torch.full((len(x),), math.inf, dtype=torch.float64)
        step = self._query_chunks(len(x), block).step
        for q0 in range(0, len(x), step):
            xq, sq = x[q0 : q0 + step], q_sq[q0 : q0 + step]
            for j0 in range(0, m, block):
                d2 = demos.sq_distances(xq, sq, j0, min(m, j0 + block)).min(dim=1).values.to(torch.float64)
                out[q0 : q0 + step] = torch.minimum(out[q0 : q0 + step], d2)
        return out

    def _pairwise(self, x: torch.Tensor) -> torch.Tensor:
        assert self._pairs is not None
        e_idx, n_idx = self._pairs
        e_pts, n_pts = self.expert.points[e_idx], self.negative.points[n_idx]
        out = torch.empty(len(x), dtype=torch.float64)
        step = max(1, self.max_tile_elements // max(len(e_idx), 1))
        for q0 in range(0, len(x), step):
            xq = x[q0 : q0 + step]
            d2_e = torch.cdist(xq, e_pts).square_()
            d2_n = torch.cdist(xq, n_pts).square_()
            p = torch.sigmoid(log_student_t_kernel(d2_e, self.alpha) - log_student_t_kernel(d2_n, self.alpha))
            out[q0 : q0 + step] = p.mean(dim=1, dtype=torch.float64)
        return out


def constraint_reward(
    states: ArrayLike,
    expert_states: ArrayLike,
    negative_states: ArrayLike,
    alpha: float = 1.0,
    form: str = "kernel-ratio",
    method: str = "exact",
    **kwargs: Any,
) -> ArrayLike:
    """CoR(s, s_E, s_N) for a batch of states, as a pure function.

    ``states (B, D)``, ``expert_states (N_E, D)``, ``negative_states (N_N, D)`` ->
    ``(B,)`` values in (0, 1). Builds a :class:`ConstraintReward` and calls it once; use the
    object directly when the demo sets are reused (training).
    """
    return ConstraintReward(expert_states, negative_states, alpha=alpha, form=form, method=method, **kwargs)(states)


CoRFunction = Callable[[ArrayLike], ArrayLike]
