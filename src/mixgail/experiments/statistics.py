"""Robust aggregate statistics over runs, as Agarwal et al. (2021, "Deep RL at the edge of the
statistical precipice") recommend: interquartile mean, stratified bootstrap confidence
intervals, probability of improvement and performance profiles.

Scores are arrays ``(runs,)`` for one task or ``(runs, tasks)`` for several (an evidence
matrix over envs); a task is one env. The bootstrap is stratified: runs are resampled with
replacement *within* each task, independently per task and per method, which is
``scipy.stats.bootstrap`` with one sample per task (``paired=False``). rliable implements the
same statistics; we use scipy because rliable 1.2.0 pins ``arch < 8``, and arch 7 fails to
import next to pandas 3 (checked here; docs/evaluation.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

LEVEL = 0.95
RESAMPLES = 5_000


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its percentile-bootstrap confidence interval."""

    value: float
    low: float
    high: float

    def text(self, digits: int = 3) -> str:
        if np.isnan(self.low) or np.isnan(self.high):
            return f"{self.value:.{digits}f} [no CI: one seed]"
        return f"{self.value:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def _tasks(scores: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(runs,)`` or ``(runs, tasks)`` -> one 1-D sample per task."""
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"scores must be (runs,) or (runs, tasks), got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("scores must be finite")
    return tuple(x[:, t] for t in range(x.shape[1]))


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% of all run scores (trim 25% each side),
    pooled over tasks (rliable's ``aggregate_iqm``)."""
    return float(sps.trim_mean(np.concatenate(_tasks(scores)), 0.25))


def _interval(
    samples: tuple[np.ndarray, ...], statistic: Callable[..., np.ndarray], point: float | np.ndarray,
    seed: int, resamples: int, level: float,
) -> tuple[np.ndarray, np.ndarray]:
    if any(len(s) < 2 for s in samples):  # a single run says nothing about the spread
        nan = np.full(np.shape(point), np.nan)
        return nan, nan
    result = sps.bootstrap(
        samples, statistic, vectorized=True, paired=False, method="percentile",
        n_resamples=resamples, confidence_level=level, rng=np.random.default_rng(seed),
    )  # fmt: skip
    return np.asarray(result.confidence_interval.low), np.asarray(result.confidence_interval.high)


def iqm_estimate(scores: np.ndarray, seed: int = 0, resamples: int = RESAMPLES, level: float = LEVEL) -> Estimate:
    """IQM with a stratified-bootstrap ``level`` confidence interval."""
    samples = _tasks(scores)

    def statistic(*tasks: np.ndarray, axis: int = -1) -> np.ndarray:
        return sps.trim_mean(np.concatenate(tasks, axis=-1), 0.25, axis=-1)

    point = iqm(scores)
    low, high = _interval(samples, statistic, point, seed, resamples, level)
    return Estimate(point, float(low), float(high))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y): the probability that a random run of X scores above a random run of Y on the
    same task (ties count 1/2; the Mann-Whitney U statistic over m * n), averaged over tasks."""
    return float(np.mean([_poi(a, b) for a, b in zip(_tasks(x), _tasks(y), strict=True)]))


def _poi(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """P(A > B) over the last axis of each (batched); shapes (..., m) and (..., n)."""
    diff = a[..., :, None] - b[..., None, :]
    return ((diff > 0) + 0.5 * (diff == 0)).mean(axis=(-1, -2))


def probability_of_improvement_estimate(
    x: np.ndarray, y: np.ndarray, seed: int = 0, resamples: int = RESAMPLES, level: float = LEVEL
) -> Estimate:
    """P(X > Y) with a stratified-bootstrap interval (X's and Y's runs resampled independently,
    within each task)."""
    xs, ys = _tasks(x), _tasks(y)
    if len(xs) != len(ys):
        raise ValueError(f"X has {len(xs)} tasks, Y {len(ys)}")
    k = len(xs)

    def statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.mean([_poi(samples[t], samples[k + t]) for t in range(k)], axis=0)

    point = probability_of_improvement(x, y)
    low, high = _interval(xs + ys, statistic, point, seed, resamples, level)
    return Estimate(point, float(low), float(high))


def performance_profile(
    scores: np.ndarray, taus: np.ndarray, seed: int = 0, resamples: int = RESAMPLES, level: float = LEVEL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The run-score distribution: the fraction of runs scoring above each ``tau`` (taus,),
    averaged over tasks, with its stratified-bootstrap band. Returns (fraction, low, high)."""
    samples = _tasks(scores)
    taus = np.asarray(taus, dtype=np.float64)

    def statistic(*tasks: np.ndarray, axis: int = -1) -> np.ndarray:
        # each task (..., runs) -> (..., taus); scipy wants the resample axis last: (taus, ...)
        fractions = np.mean([(t[..., None, :] > taus[:, None]).mean(axis=-1) for t in tasks], axis=0)
        return np.moveaxis(fractions, -1, 0)

    point = np.mean([(t[None, :] > taus[:, None]).mean(axis=-1) for t in samples], axis=0)
    low, high = _interval(samples, statistic, point, seed, resamples, level)
    return point, low, high


def mean_band(values: np.ndarray, seed: int = 0, resamples: int = 2_000, level: float = LEVEL) -> tuple[np.ndarray, np.ndarray]:
    """Percentile-bootstrap ``level`` interval of the mean over seeds at each point of a curve:
    ``values (seeds, points)`` -> ``(low (points,), high (points,))``."""
    x = np.asarray(values, dtype=np.float64)
    if x.shape[0] < 2:
        return x[0], x[0]
    result = sps.bootstrap(
        (x,), lambda a, axis=-1: np.mean(a, axis=axis), axis=0, vectorized=True, method="percentile",
        n_resamples=resamples, confidence_level=level, rng=np.random.default_rng(seed),
    )  # fmt: skip
    return np.asarray(result.confidence_interval.low), np.asarray(result.confidence_interval.high)


def area_under_curve(steps: np.ndarray, values: np.ndarray) -> float:
    """Mean score over training: the trapezoid area under (steps, values) divided by the
    steps it spans (a curve that reaches the expert sooner has a larger one)."""
    s, v = np.asarray(steps, np.float64), np.asarray(values, np.float64)
    if len(s) < 2 or s[-1] <= s[0]:
        return float(v[-1])
    return float(np.trapezoid(v, s) / (s[-1] - s[0]))
