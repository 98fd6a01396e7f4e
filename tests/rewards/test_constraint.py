"""CoR properties (ALGORITHM.md): range, symmetry point, direction, sharpness, duplication."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import mixgail
from mixgail.errors import MixgailError
from mixgail.rewards.constraint import ConstraintReward, constraint_reward
from mixgail.rewards.cor_exact import FUSED_MAX_TWICE_POWER, compile_kernel, fused_twice_power
from mixgail.rewards.forms import COR_FORMS


def _sets(seed: int = 0, dim: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    expert = rng.normal(size=(200, dim)) + 2.0
    negative = rng.normal(size=(150, dim)) - 2.0
    return expert, negative


def test_the_package_level_cor_separates_expert_from_negative_states() -> None:
    """``mixgail.constraint_reward`` / ``mixgail.ConstraintReward`` (the names the README uses)
    compute CoR: at the centre of the expert cloud it is near 1, at the negative one near 0, and
    the function and the object agree."""
    expert, negative = _sets()
    states = np.array([[2.0, 2.0, 2.0], [-2.0, -2.0, -2.0]])
    values = mixgail.constraint_reward(states, expert, negative)
    assert values.shape == (2,) and values[0] > 0.8 and values[1] < 0.2
    np.testing.assert_allclose(mixgail.ConstraintReward(expert, negative)(states), values, rtol=0, atol=0)


@pytest.mark.parametrize("form", COR_FORMS)
def test_values_lie_in_open_unit_interval(form: str) -> None:
    expert, negative = _sets()
    queries = np.random.default_rng(1).normal(size=(500, 3)) * 4
    cor = constraint_reward(queries, expert, negative, form=form)
    assert cor.shape == (500,)
    assert np.all((cor > 0) & (cor < 1))


@pytest.mark.parametrize("form", ["kernel-ratio", "nearest"])
def test_exactly_half_when_equidistant(form: str) -> None:
    # Mirror-symmetric sets: the origin is exactly as near to both (and the union mean is 0).
    expert = np.array([[1.0, 0.5], [2.0, -1.0], [0.5, 3.0]])
    negative = -expert
    cor = constraint_reward(np.zeros((1, 2)), expert, negative, form=form)
    assert cor[0] == 0.5


@pytest.mark.parametrize("form", COR_FORMS)
def test_above_half_nearer_the_expert_set(form: str) -> None:
    expert, negative = _sets()
    cor = constraint_reward(np.array([[2.0, 2.0, 2.0], [-2.0, -2.0, -2.0]]), expert, negative, form=form)
    assert cor[0] > 0.5 > cor[1]


def test_larger_alpha_is_sharper() -> None:
    expert = np.array([[1.0, 0.0]])
    negative = np.array([[-1.0, 0.0]])
    query = np.array([[3.0, 0.0]])  # twice as far from the negative as from the expert
    values = [float(constraint_reward(query, expert, negative, alpha=a)[0]) for a in (0.5, 1.0, 4.0, 50.0)]
    assert all(v > 0.5 for v in values)
    assert values == sorted(values) and values[-1] > 0.99, values  # heavier tails for small alpha


@pytest.mark.parametrize("form", ["kernel-ratio", "nearest"])
def test_duplicating_a_set_changes_nothing(form: str) -> None:
    expert, negative = _sets()
    queries = np.random.default_rng(2).normal(size=(50, 3))
    base = constraint_reward(queries, expert, negative, form=form)
    # Duplicating one set would move the union's standardisation, so pin it to compare.
    cor = ConstraintReward(expert, negative, form=form)
    dup = ConstraintReward(np.concatenate([expert, expert]), negative, form=form, state_mean=cor.mean, state_std=cor.std)
    np.testing.assert_allclose(dup(queries), cor(queries), rtol=1e-6)
    both = constraint_reward(queries, np.concatenate([expert] * 3), np.concatenate([negative] * 3), form=form)
    np.testing.assert_allclose(both, base, rtol=1e-5)


@pytest.mark.parametrize("alpha", [1.0, 3.0, 100.0])
def test_finite_far_from_all_data(alpha: float) -> None:
    expert, negative = _sets()
    far = np.array([[1e4, 1e4, 1e4], [-1e5, 3e4, 0.0]])
    cor = constraint_reward(far, expert, negative, alpha=alpha)
    assert np.all(np.isfinite(cor)) and np.all((cor > 0) & (cor < 1))


@pytest.mark.parametrize("alpha", [1.0, 2.5])
def test_chunked_float32_matches_float64_reference(alpha: float) -> None:
    expert, negative = _sets(dim=5)
    queries = np.random.default_rng(3).normal(size=(300, 5)) * 2
    # Reference: direct formula in float64 on the standardised states.
    union = np.concatenate([expert, negative])
    mu, sd = union.mean(0), union.std(0)
    z = lambda x: (x - mu) / sd
    def log_mean_k(q, s):
        d2 = ((z(q)[:, None, :] - z(s)[None, :, :]) ** 2).sum(-1)
        logk = -(alpha + 1) / 2 * np.log1p(d2 / alpha)
        mx = logk.max(1, keepdims=True)
        return (mx[:, 0] + np.log(np.exp(logk - mx).mean(1)))
    ref = 1 / (1 + np.exp(log_mean_k(queries, negative) - log_mean_k(queries, expert)))
    # Tiny tiles force many chunks in both directions.
    got = ConstraintReward(expert, negative, alpha=alpha, max_tile_elements=5000)(queries)
    np.testing.assert_allclose(got, ref, atol=1e-5)


def test_tensor_in_tensor_out_and_state_dict_round_trip() -> None:
    expert, negative = _sets()
    cor = ConstraintReward(expert, negative, alpha=2.0)
    q = torch.randn(20, 3)
    out = cor(q)
    assert isinstance(out, torch.Tensor) and out.shape == (20,)
    again = ConstraintReward.from_state_dict(cor.state_dict())
    torch.testing.assert_close(again(q), out, atol=1e-5, rtol=0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": -1.0}, "alpha"),
        ({"alpha": float("nan")}, "alpha"),
        ({"form": "bogus"}, "known forms"),
        ({"method": "bogus"}, "known methods"),
    ],
)
def test_bad_arguments(kwargs: dict, message: str) -> None:
    expert, negative = _sets()
    with pytest.raises(MixgailError, match=message):
        ConstraintReward(expert, negative, **kwargs)


def test_bad_states() -> None:
    expert, negative = _sets()
    with pytest.raises(MixgailError, match="dimension"):
        ConstraintReward(expert, negative[:, :2])
    with pytest.raises(MixgailError, match="NaN"):
        ConstraintReward(expert, np.full((3, 3), np.nan))
    with pytest.raises(MixgailError, match="dimension"):
        ConstraintReward(expert, negative)(np.zeros((2, 4)))


# ---------------------------------------------------------------- exact: the fused kernel (issue 4)
def _float64_reference(queries: np.ndarray, expert: np.ndarray, negative: np.ndarray, alpha: float) -> np.ndarray:
    """The kernel-ratio formula evaluated directly in float64 (union standardisation)."""
    union = np.concatenate([expert, negative])
    mu, sd = union.mean(0), np.maximum(union.std(0), 1e-6)

    def log_mean_k(q: np.ndarray, s: np.ndarray) -> np.ndarray:
        d2 = ((((q - mu) / sd)[:, None, :] - ((s - mu) / sd)[None, :, :]) ** 2).sum(-1)
        logk = -(alpha + 1) / 2 * np.log1p(d2 / alpha)
        mx = logk.max(1, keepdims=True)
        return mx[:, 0] + np.log(np.exp(logk - mx).mean(1))

    return 1 / (1 + np.exp(log_mean_k(queries, negative) - log_mean_k(queries, expert)))


def test_fused_kernel_folds_rank_deficient_sets_exactly() -> None:
    # A constant column and a column that is an exact linear combination of two others: the
    # fused layout drops both directions and folds the query's offset along them in.
    rng = np.random.default_rng(4)
    base = rng.normal(size=(400, 4))
    expert = np.column_stack([base, np.full(400, 3.0), base[:, 0] - 2 * base[:, 1]])
    base_n = rng.normal(size=(300, 4)) - 1.0
    negative = np.column_stack([base_n, np.full(300, 3.0), base_n[:, 0] - 2 * base_n[:, 1]])
    queries = np.column_stack([rng.normal(size=(50, 4)), rng.normal(size=50) + 3.0, rng.normal(size=50)])
    cor = ConstraintReward(expert, negative)
    assert cor.expert.fused_layout().points_t.shape[0] == 4  # rank 4 of 6
    np.testing.assert_allclose(cor(queries), _float64_reference(queries, expert, negative, 1.0), atol=1e-6)


def test_fused_kernel_matches_the_tiled_float64_path() -> None:
    expert, negative = _sets(dim=5)
    queries = np.random.default_rng(5).normal(size=(301, 5)) * 3  # not a multiple of the query group
    fused = ConstraintReward(expert, negative)(queries)
    tiled = ConstraintReward(expert, negative, dtype=torch.float64)(queries)
    np.testing.assert_allclose(fused, tiled, atol=2e-7)
    for batch in (1, 2, 4):  # short query groups repeat a row internally; only real rows count
        np.testing.assert_allclose(ConstraintReward(expert, negative)(queries[:batch]), fused[:batch], atol=1e-7)


def test_fused_kernel_powers() -> None:
    assert fused_twice_power(1.0) == 2 and fused_twice_power(2.0) == 3 and fused_twice_power(15.0) == 16
    for alpha in (0.5, 2.5, 1.0 + 1e-12, float(FUSED_MAX_TWICE_POWER), 100.0):
        assert fused_twice_power(alpha) is None  # the tiled path


@pytest.mark.parametrize("alpha", [2.0, 3.0, 4.0, 9.0, 15.0])
def test_fused_kernel_at_other_alphas_matches_float64(alpha: float) -> None:
    expert, negative = _sets(dim=5)
    queries = np.random.default_rng(6).normal(size=(301, 5)) * 3
    got = ConstraintReward(expert, negative, alpha=alpha)(queries)
    np.testing.assert_allclose(got, _float64_reference(queries, expert, negative, alpha), atol=5e-7)


def test_fused_kernel_hands_subnormal_queries_to_the_tiled_path() -> None:
    # alpha 15 (p = 8) and queries ~300 std away: (a + d^2)^-8 ~ 1e-40, below float32's normal
    # range, so the fused sums are not trusted; near queries in the same batch stay fused.
    expert, negative = _sets(dim=5)
    queries = np.concatenate([np.full((2, 5), 600.0), expert[:3] + 0.1])
    queries[1] *= -1.0
    got = ConstraintReward(expert, negative, alpha=15.0)(queries)
    ref = ConstraintReward(expert, negative, alpha=15.0, dtype=torch.float64)(queries)
    np.testing.assert_allclose(got, ref, atol=1e-6)
    assert np.all((got > 0) & (got < 1))


def test_state_dict_round_trip_is_bit_exact() -> None:
    # Large offsets and small spreads: a float32 copy of the raw states would lose digits.
    expert, negative = _sets()
    expert, negative = expert * 1e-3 + 500.0, negative * 1e-3 + 500.0
    cor = ConstraintReward(expert, negative)
    q = expert[:7] + 1e-4
    np.testing.assert_array_equal(ConstraintReward.from_state_dict(cor.state_dict())(q), cor(q))


def test_method_auto_is_exact_for_small_sets() -> None:
    expert, negative = _sets()
    assert ConstraintReward(expert, negative, method="auto").resolved_method == "exact"


def test_kernel_compiles_without_a_writable_cache(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("")
    monkeypatch.setenv("MIXGAIL_KERNEL_CACHE", str(blocker / "kernels"))
    source = "@nb.njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    assert compile_kernel("test_twice", source, "twice")(21) == 42


def test_a_call_keeps_torchs_thread_count() -> None:
    # numba's OpenMP layer shares the runtime with torch: a CoR call must not move a run that
    # pinned torch to one thread (the trainer's torch_threads) onto two.
    expert, negative = _sets()
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        ConstraintReward(expert, negative)(expert[:5])
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_centred_cor_is_zero_at_equal_distance():
    # --cor-offset 0.5 centres the term: a state as near to the expert set as to the negative
    # set gets 0, nearer the expert a bonus, nearer the negatives a penalty.
    from mixgail.rewards.constraint import constraint_reward

    expert, negative = np.array([[0.0, 0.0], [0.0, 2.0]]), np.array([[2.0, 0.0], [2.0, 2.0]])
    states = np.array([[1.0, 1.0], [1.0, 0.0], [0.2, 1.0], [1.8, 1.0]])
    centred = constraint_reward(states, expert, negative, alpha=1.0) - 0.5
    assert centred[0] == pytest.approx(0.0, abs=1e-6) and centred[1] == pytest.approx(0.0, abs=1e-6)
    assert centred[2] > 0 > centred[3]
