"""Sub-linear kernel sums for CoR (``method="knn"``): near field exact, far field expanded.

CoR's kernel-ratio form needs ``S(x) = sum_j K_a(x, y_j)`` over each demonstration set. The
Student-t kernel has heavy tails: in 20-29 dimensions almost all of S comes from states that
are *not* near x, so plain truncation to the nearest states is badly biased (measured at 1M
racing-env states: mean |CoR error| 0.19-0.21, max 0.49-0.59; docs/cor.md). This module
splits the sum:

* **Clusters.** Each set is partitioned once by k-means (faiss), C clusters (default
  :func:`default_clusters`). Per cluster it keeps the count ``n_c``, the exact mean
  ``mu_c``, ``t_c = E||y - mu_c||^2``, ``m3_c = E[(y - mu_c) ||y - mu_c||^2]``,
  ``v4_c = Var ||y - mu_c||^2`` and the radius ``R_c = max ||y - mu_c||``, and its states
  contiguously (an inverted file, as in faiss's IVF indexes).
* **Near field, exact.** For each query the ``probe`` clusters whose means are nearest hold
  its nearest neighbours (they are the candidate set of an IVF nearest-neighbour search with
  ``nprobe = probe``); every state in them contributes its exact kernel term.
* **Far field, second order.** Every other cluster contributes the expectation of the
  kernel over its members, expanded around the mean squared distance
  ``m = ||x - mu_c||^2 + t_c`` (with ``f(d2) = (1 + d2 / a)^-p``, ``p = (a + 1) / 2``)::

      n_c E f(d2) ~= n_c f(m) (1 + p (p + 1) Var(d2) / (2 (a + m)^2))
      Var(d2) = 4 w' Sigma_c w - 4 w . m3_c + v4_c,      w = x - mu_c

  with ``w' Sigma_c w ~= ||w||^2 t_c / D`` (isotropic; the full quadratic form costs D^2 per
  cluster and query). The correction factor is kept >= 0 and the term is capped at
  ``n_c f(max(|w| - R_c, 0)^2)``, the most the cluster's members can give.

* **Near field from the error budget.** How many clusters a query needs exactly depends on
  the data: on lumpy driving states the nearest ones matter, on well-separated Gaussian
  clusters the far field alone is within 1e-4 of exact. So the owner
  (:class:`mixgail.rewards.constraint.ConstraintReward`, ``max_error``) measures the
  error of each probe, smallest first (:func:`probe_candidates`, 0 = far field only), on
  :func:`calibration_queries` against exact sums, and keeps the first within
  :data:`CALIBRATION_MARGIN` of the budget (:func:`choose_probe`). A measured choice, not a
  proof: the per-cluster caps give a rigorous interval, but it is far too loose to size the
  near field with (docs/cor.md).

The plain "count times kernel at the centroid" far field (``tail="centroid"``) and no far
field at all (``tail="none"``, plain truncation) are kept for the measurements.

Cost per query and set: a row of 2C cross terms (``||x - mu_c||^2`` and ``x . m3_c``, 2Ck
multiply-adds), three vectorised passes over the C clusters and ``probe * N / C`` exact
pairs (these are what a smaller near field saves: a query's clusters are read from memory,
and queries in random clusters miss the cache on them), instead of N pairs; all in one numba kernel (one parallel region per call). Sums are
formed relative to ``u_ref = min_c 1 + max(|w_c| - R_c, 0)^2 / a``, a lower bound of
``1 + d^2 / a`` over all states, so every term is <= 1 and the largest is not tiny: no
overflow or underflow at any alpha or distance.

Why clusters and not "the k nearest neighbours plus count * kernel at the centroid for the
clusters not covered by them": measured (docs/cor.md), that variant, and one that corrects
each neighbour's cluster term by its Taylor residual, do no better than the cluster far field
alone and get worse as k grows, because a cluster that straddles the k-th neighbour's
radius is poorly described by its moments once its nearest members are taken out.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from mixgail.errors import MixgailError
from mixgail.rewards.cor_exact import (
    FASTMATH_SOURCE,
    FusedLayout,
    compile_kernel,
    padded_rows,
    run_on_torch_threads,
    unrolled_dot_source,
)

TAILS = ("second-order", "centroid", "none")
_TAIL_CODE = {"none": 0, "centroid": 1, "second-order": 2}


def default_probe(alpha: float) -> int:
    """Clusters summed exactly per query: 2 up to alpha = 4, more for sharper kernels.

    A sharper kernel puts more of the sum near the query, where the far-field expansion is
    least accurate; measured on lumpy 5-D sets (tests/rewards/test_cor_knn.py's data), max
    |CoR error| with probe 2 / 8 / 16: alpha 1: 0.002 / - / -, alpha 10: 0.017 / 0.003 / 0.002,
    alpha 50: 0.039 / 0.009 / 0.005 (docs/cor.md).
    """
    if alpha <= 4.0:
        return 2
    return 8 if alpha <= 20.0 else 16


CALIBRATION_QUERIES = 1024
"""Sample queries on which the near field is chosen from the error budget (:func:`choose_probe`)."""
CALIBRATION_MARGIN = 0.8
"""The chosen near field keeps the calibration queries' max |CoR error| under this fraction of
the budget: unseen queries (and more of them: the max grows with their number) have room
left before they reach it (docs/cor.md, "Spending the error budget")."""
OFF_DATA_SCALE = 3.0
"""The off-data calibration queries reach this many standard deviations (per dimension) from
the demonstrations (:func:`calibration_queries`)."""
PROBE_STEPS = (0, 1, 2, 3, 4, 6, 8, 12, 16)
"""Near fields (clusters summed exactly) tried first by calibration, smallest first."""


def probe_candidates(num_clusters: int, alpha: float = 1.0) -> list[int]:
    """Near fields calibration tries, smallest first: :data:`PROBE_STEPS`, then doubling,
    ending with ``num_clusters`` (every cluster exact: no approximation left).

    For sharp kernels (alpha > 4) none below :func:`default_probe`: their far field is
    accurate only for clusters well away from the query, and calibration queries did not
    find every place where a smaller near field fails (broad queries at alpha 10,
    tests/rewards/test_cor_knn.py).
    """
    floor = 0 if alpha <= 4.0 else default_probe(alpha)
    steps = [p for p in PROBE_STEPS if floor <= p < num_clusters] or [min(floor, num_clusters)]
    while 0 < steps[-1] < num_clusters / 2:
        steps.append(steps[-1] * 2)
    return steps + [num_clusters] if steps[-1] < num_clusters else steps


def choose_probe(max_error_at: Callable[[int], float], candidates: Sequence[int], target: float) -> tuple[int, dict[int, float]]:
    """The smallest near field whose measured error is within ``target``.

    Args:
        max_error_at: probe -> max |CoR error| against exact on the calibration queries.
        candidates: probes in increasing order (cost grows with the probe); the last one must
            be exact (every cluster), so that some candidate always qualifies.
        target: the error allowed on the calibration queries (budget x :data:`CALIBRATION_MARGIN`).

    Returns:
        (the chosen probe, {probe: measured error} for every candidate tried).
    """
    measured: dict[int, float] = {}
    for probe in candidates:
        measured[probe] = float(max_error_at(probe))
        if measured[probe] <= target:
            return probe, measured
    return candidates[-1], measured


def calibration_queries(sets: Sequence[tuple[ClusterIndex, np.ndarray]], num: int, seed: int) -> np.ndarray:
    """Query states for calibrating the near field: ``(num, D)`` float32, standardised.

    Policy states are unknown when the index is built; where they can be is known: on or next
    to the demonstrations (a policy that imitates well; identical reset states), between the
    two sets (one that does not yet) and off the data (an untrained one). So, in equal shares:
    per set, points on the segment between a random state and another state of its own
    cluster (a uniform fraction of the way, so some land next to or on a state); points on
    segments between a state of one set and a state of the other; and states of either set
    moved by normal noise of a uniform scale up to :data:`OFF_DATA_SCALE` standard deviations
    of the data per dimension.

    Args:
        sets: ``(index, points (N, D))`` per demonstration set, the points those it indexes.
        num: queries wanted.
        seed: sampling seed.
    """
    rng = np.random.default_rng(seed)
    share = num // (len(sets) + 2)
    out = []
    for index, points in sets:
        pos = rng.integers(index.num_states, size=share)
        cluster = np.searchsorted(index.offsets, pos, side="right") - 1
        lo, size = index.offsets[cluster], np.diff(index.offsets)[cluster]
        other = lo + (rng.random(share) * size).astype(np.int64)
        out.append(_along(points[index.order[pos]], points[index.order[other]], rng))
    union = np.concatenate([points for _, points in sets])
    first, second = sets[0][1], sets[-1][1]
    out.append(_along(first[rng.integers(len(first), size=share)], second[rng.integers(len(second), size=share)], rng))
    rest = num - share * (len(sets) + 1)
    scale = rng.uniform(0.0, OFF_DATA_SCALE, size=(rest, 1))
    out.append(union[rng.integers(len(union), size=rest)] + scale * rng.normal(size=(rest, union.shape[1])))
    return np.concatenate(out).astype(np.float32)


def _along(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Points a uniform fraction of the way from each row of ``a`` to the same row of ``b``."""
    return a + rng.random((len(a), 1)) * (b - a)


def default_clusters(num_states: int) -> int:
    """Clusters for a set of ``num_states`` states: ~1.5 sqrt(N), at least 400, at most N / 16.

    Per query the far field costs ~2 C D multiply-adds and the near field ~probe N D / C;
    1.5 sqrt(N) balances them for probe ~2 at 500k states. Smaller sets get relatively more
    (smaller) clusters: the cost is small there and the far-field expansion, whose error
    grows with the cluster spread, needs them (RCCar-v0, 5k states per set: max |CoR error|
    0.012 with 106 clusters, 0.005 with 300; bench/cor_scale.py, docs/cor.md).
    """
    n = int(num_states)
    return max(1, min(n // 16, max(400, round(1.5 * math.sqrt(n)))))


@dataclass
class ClusterIndex:
    """One demonstration set clustered for near/far kernel sums (see the module doc).

    Attributes (C clusters, N states, D dimensions):
        order: ``(N,)`` int64, the original row of each state in cluster order.
        offsets: ``(C + 1,)`` int64, cluster c holds sorted rows ``offsets[c]:offsets[c+1]``.
        centroids: ``(C, D)`` float64 exact member means.
        counts, spread, fourth, radius: ``(C,)`` float64: n_c, t_c, v4_c, R_c.
        third: ``(C, D)`` float64 m3_c.
    """

    order: np.ndarray
    offsets: np.ndarray
    centroids: np.ndarray
    counts: np.ndarray
    spread: np.ndarray
    third: np.ndarray
    fourth: np.ndarray
    radius: np.ndarray

    def __post_init__(self) -> None:
        self._layout: FusedLayout | None = None

    # ------------------------------------------------------------------ build / save / load
    @classmethod
    def build(cls, points: np.ndarray, num_clusters: int | None = None, seed: int = 0, niter: int = 20) -> ClusterIndex:
        """Cluster ``points (N, D)`` (standardised, float32) with faiss k-means and index them.

        Args:
            points: the set's states.
            num_clusters: C (default :func:`default_clusters`); clipped to N; clusters left
                empty by k-means are dropped.
            seed: k-means seed.
            niter: k-means iterations.
        """
        import faiss  # lazy: only knn needs it

        points = np.ascontiguousarray(points, dtype=np.float32)
        n, dim = points.shape
        c = default_clusters(n) if num_clusters is None else int(num_clusters)
        if c < 1:
            raise MixgailError(f"knn_clusters must be >= 1, got {num_clusters}")
        c = min(c, n)
        if c == 1:
            assign = np.zeros(n, np.int64)
        else:
            km = faiss.Kmeans(dim, c, niter=niter, seed=int(seed), verbose=False,
                              min_points_per_centroid=1, max_points_per_centroid=256)
            km.train(points)
            _, nearest = km.index.search(points, 1)
            assign = nearest[:, 0].astype(np.int64)
        order = np.argsort(assign, kind="stable")
        return cls._from_partition(points, order, np.bincount(assign, minlength=c))

    @classmethod
    def _from_partition(cls, points: np.ndarray, order: np.ndarray, sizes: np.ndarray) -> ClusterIndex:
        """Moments of the clusters given the cluster-sorted ``order`` and cluster ``sizes``."""
        sizes = sizes[sizes > 0]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        starts = offsets[:-1]
        sorted_pts = points[order].astype(np.float64)
        counts = sizes.astype(np.float64)
        centroids = np.add.reduceat(sorted_pts, starts, axis=0) / counts[:, None]
        delta = sorted_pts - np.repeat(centroids, sizes, axis=0)
        r2 = np.einsum("ij,ij->i", delta, delta)
        spread = np.add.reduceat(r2, starts) / counts
        third = np.add.reduceat(delta * r2[:, None], starts, axis=0) / counts[:, None]
        fourth = np.maximum(np.add.reduceat(r2 * r2, starts) / counts - spread * spread, 0.0)
        radius = np.sqrt(np.maximum.reduceat(r2, starts))
        index = cls(order.astype(np.int64), offsets, centroids, counts, spread, third, fourth, radius)
        index._set_points(points)
        return index

    def _set_points(self, points: np.ndarray) -> None:
        """Lay out the states and the cluster moments for the query kernel.

        Everything is expressed in the set's principal frame (:class:`FusedLayout`: centred,
        rotated, directions without extent dropped), where distances are unchanged and the
        dot products are shorter; float32 for the kernel's vector loops.
        """
        layout = FusedLayout.build(points[self.order])
        self._layout = layout
        mu = (self.centroids - layout.center) @ layout.basis  # (C, k)
        m3 = self.third @ layout.basis  # m3_c lies in the span of the deviations: exact
        # Cross terms, for all clusters c at once: with the query's z = z(x),
        #   z . W[:, c] + b[c]      = |x - mu_c|^2 - |x|^2   (W = -2 mu_c, b = |mu_c|^2),
        #   z . W[:, C + c] + b[C + c] = (x - mu_c) . m3_c      (W = m3_c, b = -mu_c . m3_c).
        self._cross_w = padded_rows(np.concatenate([-2.0 * mu.T, m3.T], 1))
        self._cross_b = np.concatenate([np.einsum("ck,ck->c", mu, mu), -np.einsum("ck,ck->c", mu, m3)]).astype(
            np.float32
        )
        self._radius32 = self.radius.astype(np.float32)
        self._stats32 = tuple(a.astype(np.float32) for a in (self.counts, self.spread, self.fourth))

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The index as plain tensors (weights-only loadable); the states themselves are not
        included (the owner stores them once)."""
        return {name: torch.from_numpy(np.ascontiguousarray(getattr(self, name))) for name in _SAVED}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any], points: np.ndarray) -> ClusterIndex:
        """Rebuild from :meth:`state_dict` and the same ``points (N, D)`` (no k-means rerun)."""
        try:
            arrays = {name: torch.as_tensor(state[name]).numpy() for name in _SAVED}
        except KeyError as missing:
            raise MixgailError(f"saved knn index lacks {missing}") from None
        points = np.asarray(points, dtype=np.float32)
        n, dim = points.shape
        order, offsets, centroids = arrays["order"], arrays["offsets"], arrays["centroids"]
        if order.shape != (n,) or offsets[-1] != n or centroids.shape[1:] != (dim,):
            raise MixgailError(
                f"saved knn index is for {int(offsets[-1])} states of dimension {centroids.shape[-1]}, "
                f"got {n} of dimension {dim}"
            )
        index = cls(**{k: v.astype(np.int64 if k in ("order", "offsets") else np.float64) for k, v in arrays.items()})
        index._set_points(points)
        return index

    # ------------------------------------------------------------------ queries
    @property
    def layout(self) -> FusedLayout:
        """The set's states in its principal frame, in cluster order: a :class:`FusedLayout`,
        so exact sums (:func:`mixgail.rewards.cor_exact.fused_kernel_sums`) run on it too."""
        assert self._layout is not None  # set by build / from_state_dict
        return self._layout

    @property
    def num_clusters(self) -> int:
        return len(self.counts)

    @property
    def num_states(self) -> int:
        return int(self.offsets[-1])

    def nbytes(self) -> int:
        """Bytes held by the index (its state layout included)."""
        arrays = [getattr(self, name) for name in _SAVED]
        if self._layout is not None:
            arrays += [self._layout.points_t, self._layout.sq_norms, self._cross_w, self._cross_b,
                       self._radius32, *self._stats32]
        return int(sum(a.nbytes for a in arrays))

    def log_kernel_sums(self, x: np.ndarray, alpha: float, probe: int, tail: str = "second-order") -> np.ndarray:
        """``log sum_j K_a(x_i, y_j)`` over the set, for each query: (Q,) float64.

        Args:
            x: ``(Q, D)`` standardised queries.
            alpha: kernel sharpness a > 0.
            probe: clusters nearest each query summed exactly (0: the far field alone; all
                clusters: exact).
            tail: far field: "second-order" (default), "centroid" (count * K(x, mu_c)) or
                "none" (plain truncation to the near field).
        """
        if tail not in _TAIL_CODE:
            raise MixgailError(f"unknown knn tail {tail!r}; known: {', '.join(TAILS)}")
        if probe < 0:
            raise MixgailError(f"knn_probe must be >= 0, got {probe}")
        x = np.ascontiguousarray(x, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.centroids.shape[1]:
            raise MixgailError(f"queries must be (Q, {self.centroids.shape[1]}), got {x.shape}")
        probe = min(int(probe), self.num_clusters)
        layout = self._layout
        xc = x.astype(np.float64) - layout.center
        z = layout.project(xc)
        x2 = np.einsum("ij,ij->i", xc, xc).astype(np.float32)
        kernel = _query_kernel(z.shape[1])
        out = np.empty(len(x), np.float64)
        run_on_torch_threads(kernel, z, x2, self._cross_w, self._cross_b, layout.points_t, layout.sq_norms,
                             self.offsets, *self._stats32, self._radius32, 1.0 / float(alpha),
                             (float(alpha) + 1.0) / 2.0, probe, _TAIL_CODE[tail], out)
        return out


_SAVED = ("order", "offsets", "centroids", "counts", "spread", "third", "fourth", "radius")


_HELPERS = '''
F0 = np.float32(0.0)
F1 = np.float32(1.0)
F4 = np.float32(4.0)
F05 = np.float32(0.5)


@nb.njit(fastmath=FASTMATH, inline="always", cache=True)
def _pow(x, power):
    return x if power == F1 else x**power


@nb.njit(fastmath=FASTMATH, inline="always", cache=True)
def _far_term(w2, w, m3_dot, count, spread, fourth, radius, u_ref, inv_a, power, inv_dim, tail):
    # One cluster's far-field estimate of sum_j (u_ref / (1 + d_j^2 / a))^p (module doc), all
    # float32 (16 lanes); w2 = |x - mu_c|^2, w = |x - mu_c|. Called with literal tail / power
    # in the hot loops so that the branches fold away and the loop vectorises.
    if tail == 0:
        return F0
    if tail == 1:
        return count * _pow(u_ref / (F1 + w2 * inv_a), power)
    gap = max(w - radius, F0)
    hi = _pow(u_ref / (F1 + gap * gap * inv_a), power)
    rg = F1 / (F1 + (w2 + spread) * inv_a)
    var = F4 * (w2 * spread * inv_dim - m3_dot) + fourth
    h = inv_a * rg
    factor = max(F1 + F05 * power * (power + F1) * var * h * h, F0)
    return count * min(_pow(u_ref * rg, power) * factor, hi)
'''


@functools.cache
def _query_kernel(dim: int) -> Any:
    """Compile (once per state dimension) the per-query near/far kernel.

    The near-field dot product is unrolled over the dimension (see
    :func:`mixgail.rewards.cor_exact.unrolled_dot_source`); the cluster loops are plain.
    """
    dot = unrolled_dot_source(dim, "x", "yt", "j")
    dot_w = unrolled_dot_source(dim, "x", "cross_w", "c")
    load_x = "\n".join(f"        x_{d} = xs[q, {d}]" for d in range(dim))
    far_args = "w2s[c], ws[c], cross[num_c + c], counts[c], spread[c], fourth[c], radius[c], uf, ia32"
    source = f'''
@nb.njit(fastmath=FASTMATH, parallel=True, nogil=True, cache=True)
def query(xs, xsq, cross_w, cross_b, yt, ysq, offsets, counts, spread, fourth, radius, inv_a, power, probe,
          tail, out):
    num_c = counts.shape[0]
    for q in nb.prange(xs.shape[0]):
{load_x}
        x2f = xsq[q]
        # The query's cross terms for all clusters (module doc), a GEMM row: one loop, one
        # store stream, vectorised over clusters. A torch GEMM here measured slower, and a
        # second parallel region per call costs a scheduler time slice on a busy machine.
        cross = np.empty(cross_b.shape[0], np.float32)
        for c in range(np.uint64(cross_b.shape[0])):
            cross[c] = cross_b[c] + {dot_w}
        # Pass 1, vectorised over clusters (no reductions in it: without nnan a min
        # reduction would not vectorise): |x - mu_c|^2, |x - mu_c| and the lower bound
        # 1 + max(|x - mu_c| - R_c, 0)^2 / a of 1 + d^2 / a over cluster c.
        w2s = np.empty(num_c, np.float32)
        ws = np.empty(num_c, np.float32)
        lbs = np.empty(num_c, np.float32)
        ia32 = np.float32(inv_a)
        for c in range(np.uint64(num_c)):
            w2 = max(x2f + cross[c], np.float32(0.0))
            w = np.sqrt(w2)
            w2s[c] = w2
            ws[c] = w
            gap = max(w - radius[c], np.float32(0.0))
            lbs[c] = np.float32(1.0) + gap * gap * ia32
        # Pass 2, scalar: u_ref = min of the bounds (below it by a float32 rounding, so that
        # it stays a strict bound) and the probe nearest cluster means (insertion into a
        # short sorted list).
        u_ref = np.inf
        sel = np.full(max(probe, 1), -1, np.int64)
        seld = np.full(max(probe, 1), np.inf)
        for c in range(num_c):
            u_ref = min(u_ref, np.float64(lbs[c]))
            w2 = np.float64(w2s[c])
            if probe > 0 and w2 < seld[probe - 1]:
                k = probe - 1
                while k > 0 and seld[k - 1] > w2:
                    seld[k] = seld[k - 1]
                    sel[k] = sel[k - 1]
                    k -= 1
                seld[k] = w2
                sel[k] = c
        u_ref *= 1.0 - 1e-6
        # Far field over all clusters, then the near ones taken out again: every term is
        # clamped to <= its count, so the subtraction loses nothing (no huge near terms).
        # Literal tail / power arguments let the branches of _far_term fold away.
        uf = np.float32(u_ref)
        pf = np.float32(power)
        far32 = np.float32(0.0)
        if tail == 2 and power == 1.0:
            for c in range(np.uint64(num_c)):
                far32 += _far_term({far_args}, F1, INV_DIM, 2)
        elif tail == 2:
            for c in range(np.uint64(num_c)):
                far32 += _far_term({far_args}, pf, INV_DIM, 2)
        elif tail == 1 and power == 1.0:
            for c in range(np.uint64(num_c)):
                far32 += _far_term({far_args}, F1, INV_DIM, 1)
        elif tail == 1:
            for c in range(np.uint64(num_c)):
                far32 += _far_term({far_args}, pf, INV_DIM, 1)
        far = np.float64(far32)
        for k in range(probe):
            c = sel[k]
            far -= np.float64(_far_term({far_args}, pf, INV_DIM, tail))
        total = max(far, 0.0)
        # Near field: exact terms, float32 per cluster (vectorised), added into float64.
        # Unsigned bounds spare every load numba's negative-index test (4x faster).
        ia = np.float32(inv_a)
        rf = np.float32(u_ref)
        for k in range(probe):
            c = sel[k]
            s = np.float32(0.0)
            if power == 1.0:
                for j in range(np.uint64(offsets[c]), np.uint64(offsets[c + 1])):
                    d2 = max(x2f + ysq[j] + {dot}, np.float32(0.0))
                    s += rf / (np.float32(1.0) + d2 * ia)
            else:
                for j in range(np.uint64(offsets[c]), np.uint64(offsets[c + 1])):
                    d2 = max(x2f + ysq[j] + {dot}, np.float32(0.0))
                    s += (rf / (np.float32(1.0) + d2 * ia)) ** pf
            total += s
        out[q] = -power * math.log(u_ref) + math.log(total)
'''
    text = (_HELPERS + source).replace("FASTMATH", FASTMATH_SOURCE).replace("INV_DIM", f"np.float32({1.0 / dim!r})")
    return compile_kernel(f"cor_knn_d{dim}", text, "query")
