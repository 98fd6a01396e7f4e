"""knn CoR (issue 7): agreement with exact, the tail correction, the saved index, auto."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from mixgail.errors import MixgailError
from mixgail.rewards import constraint
from mixgail.rewards.constraint import (
    AUTO_KNN_MIN_STATES,
    ConstraintReward,
    resolve_method,
)
from mixgail.rewards.cor_knn import ClusterIndex, default_clusters, default_probe

BOUND = 0.01
"""The documented max |CoR error| of knn against exact (docs/cor.md)."""


def _blobs(n: int, dim: int, centres: int, seed: int, shift: float) -> np.ndarray:
    """A lumpy set: Gaussian blobs of unequal widths, like states along a few drives."""
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(centres, dim)) * 2.0 + shift
    widths = rng.uniform(0.2, 1.0, size=centres)
    which = rng.integers(centres, size=n)
    return means[which] + rng.normal(size=(n, dim)) * widths[which, None]


def _data(dim: int = 4, n: int = 3000, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    expert = _blobs(n, dim, 6, seed, 0.7)
    negative = _blobs(n // 2, dim, 5, seed + 1, -0.7)
    rng = np.random.default_rng(seed + 2)
    queries = np.concatenate([expert[rng.choice(len(expert), 300)] + rng.normal(size=(300, dim)) * 0.3,
                              rng.normal(size=(300, dim)) * 3.0])
    return expert, negative, queries


@pytest.mark.parametrize("dim, alpha", [(3, 1.0), (5, 1.0), (5, 2.5)])
def test_knn_agrees_with_exact_within_the_bound(dim: int, alpha: float) -> None:
    expert, negative, queries = _data(dim)
    exact = ConstraintReward(expert, negative, alpha=alpha, method="exact")(queries)
    knn = ConstraintReward(expert, negative, alpha=alpha, method="knn")
    assert knn.resolved_method == "knn"
    got = knn(queries)
    assert np.all((got > 0) & (got < 1))
    assert np.abs(got - exact).max() <= BOUND


def test_probing_every_cluster_is_exact() -> None:
    expert, negative, queries = _data(3)
    exact = ConstraintReward(expert, negative)(queries)
    knn = ConstraintReward(expert, negative, method="knn", knn_clusters=20, knn_probe=20)
    np.testing.assert_allclose(knn(queries), exact, atol=1e-6)


def test_tail_correction_improves_on_plain_truncation() -> None:
    expert, negative, queries = _data(5)
    cor = ConstraintReward(expert, negative, method="knn", knn_probe=2)
    x = cor._standardise(torch.as_tensor(queries, dtype=torch.float64)).numpy()
    exact_log = ConstraintReward(expert, negative).log_means(queries)

    def cor_error(tail: str) -> float:
        log_e = cor._knn["expert"].log_kernel_sums(x, 1.0, 2, tail) - np.log(len(expert))
        log_n = cor._knn["negative"].log_kernel_sums(x, 1.0, 2, tail) - np.log(len(negative))
        ref = torch.sigmoid(exact_log[0] - exact_log[1]).numpy()
        return float(np.abs(1 / (1 + np.exp(log_n - log_e)) - ref).max())

    none, centroid, second = cor_error("none"), cor_error("centroid"), cor_error("second-order")
    # Heavy tails: dropping the far field is badly biased; the centroid tail helps, the
    # second-order one most (the numbers in docs/cor.md come from bench/cor_scale.py).
    assert none > 0.05
    assert second < centroid < none
    assert second <= BOUND


def test_saved_index_reloads_and_gives_the_same_values(monkeypatch: pytest.MonkeyPatch) -> None:
    expert, negative, queries = _data(5)
    cor = ConstraintReward(expert, negative, alpha=1.5, method="knn", knn_probe=3, seed=7)
    before = cor(queries)
    buffer = io.BytesIO()
    torch.save(cor.state_dict(), buffer)
    buffer.seek(0)
    state = torch.load(buffer, weights_only=True)

    def no_rebuild(*args: object, **kwargs: object) -> None:
        raise AssertionError("a reloaded index must not re-run k-means")

    monkeypatch.setattr(ClusterIndex, "build", no_rebuild)
    again = ConstraintReward.from_state_dict(state)
    assert again.resolved_method == "knn" and again.knn_probe == 3
    np.testing.assert_array_equal(again(queries), before)


def test_index_moments_and_layout() -> None:
    points = _blobs(2000, 3, 4, 3, 0.0).astype(np.float32)
    index = ClusterIndex.build(points, num_clusters=16, seed=1)
    assert index.num_states == 2000 and index.num_clusters <= 16
    assert sorted(index.order.tolist()) == list(range(2000))
    assert index.counts.sum() == 2000 and np.all(np.diff(index.offsets) == index.counts)
    for c in (0, index.num_clusters - 1):
        members = points[index.order[index.offsets[c] : index.offsets[c + 1]]].astype(np.float64)
        np.testing.assert_allclose(index.centroids[c], members.mean(0), atol=1e-9)
        dev = members - members.mean(0)
        np.testing.assert_allclose(index.spread[c], (dev**2).sum(1).mean(), rtol=1e-9)
        np.testing.assert_allclose(index.radius[c], np.sqrt((dev**2).sum(1).max()), rtol=1e-9)


@pytest.mark.parametrize("alpha", [1.0, 100.0])
def test_knn_finite_far_from_all_data(alpha: float) -> None:
    expert, negative, _ = _data(3)
    far = np.array([[1e4, 1e4, 1e4], [-1e5, 3e4, 0.0], [50.0, -40.0, 30.0]])
    cor = ConstraintReward(expert, negative, alpha=alpha, method="knn")(far)
    assert np.all(np.isfinite(cor)) and np.all((cor > 0) & (cor < 1))
    exact = ConstraintReward(expert, negative, alpha=alpha)(far)
    assert np.abs(cor - exact).max() <= BOUND


def test_auto_switches_at_the_documented_size(monkeypatch: pytest.MonkeyPatch) -> None:
    assert resolve_method("auto", "kernel-ratio", AUTO_KNN_MIN_STATES) == "exact"
    assert resolve_method("auto", "kernel-ratio", AUTO_KNN_MIN_STATES + 1) == "knn"
    assert resolve_method("auto", "nearest", 10 * AUTO_KNN_MIN_STATES) == "exact"  # knn: kernel-ratio only
    # The object follows the same rule (threshold lowered so the test stays small).
    monkeypatch.setattr(constraint, "AUTO_KNN_MIN_STATES", 1000)
    expert, negative, _ = _data(3, n=600)  # 600 + 300 states
    assert ConstraintReward(expert, negative, method="auto").resolved_method == "exact"
    expert, negative, _ = _data(3, n=800)  # 800 + 400 states
    auto = ConstraintReward(expert, negative, method="auto")
    assert auto.resolved_method == "knn" and auto.method == "auto"
    assert ConstraintReward.from_state_dict(auto.state_dict()).resolved_method == "knn"


def test_default_clusters() -> None:
    assert default_clusters(1) == 1
    assert default_clusters(3_000) == 187  # N / 16: small sets get small clusters
    assert default_clusters(10_000) == 400
    assert default_clusters(500_000) == 1061  # 1.5 sqrt(N)


def test_empty_and_single_queries() -> None:
    expert, negative, queries = _data(3)
    cor = ConstraintReward(expert, negative, method="knn")
    assert cor(np.zeros((0, 3))).shape == (0,)
    np.testing.assert_allclose(cor(queries[5:6]), cor(queries)[5:6], atol=1e-7)  # GEMM blocking only


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"method": "knn", "form": "pairwise"}, "kernel-ratio"),
        ({"method": "knn", "knn_probe": 0}, "knn_probe"),
        ({"method": "knn", "knn_clusters": 0}, "knn_clusters"),
    ],
)
def test_bad_knn_arguments(kwargs: dict, message: str) -> None:
    expert, negative, queries = _data(3, n=400)
    with pytest.raises(MixgailError, match=message):
        ConstraintReward(expert, negative, **kwargs)(queries)


def test_saved_index_for_other_states_is_refused() -> None:
    expert, negative, _ = _data(3, n=400)
    state = ConstraintReward(expert, negative, method="knn").state_dict()
    state["expert_states"] = state["expert_states"][:-1]
    with pytest.raises(MixgailError, match="saved knn index"):
        ConstraintReward.from_state_dict(state)


def test_sharper_kernels_probe_more_and_stay_within_the_bound() -> None:
    expert, negative, queries = _data(5)
    cor = ConstraintReward(expert, negative, alpha=10.0, method="knn")
    assert cor.knn_probe == default_probe(10.0) > default_probe(1.0)
    exact = ConstraintReward(expert, negative, alpha=10.0)(queries)
    assert np.abs(cor(queries) - exact).max() <= BOUND
