"""Confidence intervals of a risk from the spread between simulation batches (bootstrap), their
safe-side upper end for right-skewed sums (``safe_upper``), and exact bounds where the hits
are few (ADR 0013).

Pure functions, no Django. Monte Carlo (sampling) uncertainty only: N_i, V and the simulator
parameters are taken as exact. Batches are iid (each holds every source in proportion, with
its own random start: ``simulator.sources``), so they are what is resampled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CI_LEVEL",
    "CI_RESAMPLES",
    "MIN_HITS",
    "ConfidenceInterval",
    "bootstrap_ci",
    "bootstrap_many",
    "bounded_interval",
    "exact_upper",
    "gamma_quantile",
    "poisson_upper",
    "resolved",
    "safe_upper",
    "segment_bootstrap",
    "stratified_upper",
]

#: Bootstrap resamples of the QRA's confidence intervals (fixed seed: reproducible intervals).
CI_RESAMPLES = 1000
CI_LEVEL = 0.95
#: Below this many hits (releases reaching a section) a class's bootstrap interval is not
#: trusted alone: its exact (Clopper-Pearson) bound is added to the upper end (ADR 0013).
MIN_HITS = 10


class ConfidenceInterval(NamedTuple):
    """A point estimate and a bootstrap percentile interval (same unit as the values)."""

    estimate: float
    low: float | None
    high: float | None
    level: float


def bootstrap_ci(
    chunk_values: ArrayLike,
    weights: ArrayLike | None = None,
    n_boot: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> ConfidenceInterval:
    """Confidence interval of a risk from the spread between simulation chunks.

    The estimate is the weighted mean of the chunk values (weights = releases per chunk). The
    chunks are resampled with replacement ``n_boot`` times (a fixed ``seed``, so the interval
    is reproducible) and the interval is the central ``level`` range of the resampled means
    (percentile bootstrap).

    Parameters
    ----------
    chunk_values : array_like of shape (n_chunks,)
        The quantity computed from each chunk alone, e.g. the class or section risk per year.
    weights : array_like of shape (n_chunks,), optional
        Releases per chunk, > 0; equal weights if omitted.
    n_boot : int
        Number of bootstrap resamples, >= 1.
    seed : int
        Seed of the resampling (``numpy.random.default_rng``).
    level : float
        Coverage, 0 < level < 1.

    Returns
    -------
    ConfidenceInterval
        ``(estimate, low, high, level)``; ``low`` and ``high`` are None with fewer than two
        chunks (no spread to learn from).

    Notes
    -----
    This is Monte Carlo (sampling) uncertainty only: N_i, V and the simulator parameters are
    taken as exact. The risk is linear in the per-release counts and widths below the exposure
    cap, so the weighted mean of chunk risks equals the risk of the pooled chunks there.
    """
    values = np.asarray(chunk_values, dtype=np.float64).ravel()
    if values.size == 0:
        raise ValueError("bootstrap_ci needs at least one chunk value")
    if not np.all(np.isfinite(values)):
        raise ValueError("chunk values must be finite")
    if weights is None:
        w = np.ones_like(values)
    else:
        w = np.asarray(weights, dtype=np.float64).ravel()
        if w.shape != values.shape:
            raise ValueError(f"weights has {w.size} entries for {values.size} chunk values")
        if not (np.all(np.isfinite(w)) and np.all(w > 0)):
            raise ValueError("weights (releases per chunk) must be finite and > 0")
    if int(n_boot) != n_boot or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1, got {n_boot!r}")
    if not (0.0 < level < 1.0):
        raise ValueError(f"level must be between 0 and 1 (exclusive), got {level!r}")
    estimate = float(np.sum(w * values) / np.sum(w))
    if values.size < 2:
        return ConfidenceInterval(estimate, None, None, level)
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, values.size, size=(int(n_boot), values.size))
    picked_w = w[picks]
    means = np.sum(picked_w * values[picks], axis=1) / np.sum(picked_w, axis=1)
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return ConfidenceInterval(estimate, float(low), float(high), level)


def bootstrap_many(
    values: np.ndarray,
    weights: np.ndarray,
    n_boot: int = CI_RESAMPLES,
    seed: int = 0,
    level: float = CI_LEVEL,
) -> tuple[np.ndarray, np.ndarray]:
    """``bootstrap_ci`` for many series at once: ``values`` and ``weights`` of shape
    (n_chunks, n_series) -> (low, high), each of shape (n_series,).

    The same resampling (same seed, same draws) as :func:`bootstrap_ci` applied to each
    column, as one matrix product instead of one call per series.
    """
    n_chunks = values.shape[0]
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n_chunks, size=(int(n_boot), n_chunks))
    times_picked = np.zeros((int(n_boot), n_chunks))
    np.add.at(times_picked, (np.arange(int(n_boot))[:, None], picks), 1.0)
    means = (times_picked @ (weights * values)) / (times_picked @ weights)
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail], axis=0)
    return low, high


def _binomial_cdf(hits: int, n: int, p: float) -> float:
    """P(X <= hits) for X ~ Binomial(n, p), summed in log space (hits small against n)."""
    if p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 0.0 if hits < n else 1.0
    k = np.arange(hits + 1, dtype=np.float64)
    log_choose = (
        math.lgamma(n + 1)
        - np.array([math.lgamma(x + 1) for x in k])
        - np.array([math.lgamma(n - x + 1) for x in k])
    )
    return float(np.sum(np.exp(log_choose + k * math.log(p) + (n - k) * math.log1p(-p))))


def exact_upper(hits: int, n: int, level: float = CI_LEVEL) -> float:
    """One-sided ``level`` exact (Clopper-Pearson) upper bound on a probability seen ``hits``
    times in ``n`` independent trials: the p with P(X <= hits; n, p) = 1 - level.

    Its coverage is at least ``level`` for every p (the binomial is stochastically increasing
    in p). With ``hits = 0`` it is ``1 - (1 - level)^(1/n)`` (about 3/n at 95 %, the rule of
    three). ``n = 0``: 1 (nothing known).

    On the QRA's releases (``simulator.sources``: systematic sampling per batch) the trials
    are not independent; the bound stays on the safe side because the cells of each source
    area are permuted before the pass, which makes the hits, given the batches' starts, a
    Poisson-binomial sum (sampling without replacement), less spread than the binomial
    (Hoeffding 1963, 1956). Limits (ADR 0013, point 5): the one-release jitter of each
    area's count with the start, and cells of unequal weight, are not covered by the proof.
    """
    hits, n = int(hits), int(n)
    if n < 0 or hits < 0 or hits > n:
        raise ValueError(f"need 0 <= hits <= n, got hits={hits}, n={n}")
    if not (0.0 < level < 1.0):
        raise ValueError(f"level must be between 0 and 1 (exclusive), got {level!r}")
    alpha = 1.0 - level
    if n == 0 or hits == n:
        return 1.0
    if hits == 0:
        return -math.expm1(math.log(alpha) / n)
    low, high = hits / n, 1.0
    for _ in range(100):  # bisection: the cdf decreases in p
        mid = 0.5 * (low + high)
        if _binomial_cdf(hits, n, mid) > alpha:
            low = mid
        else:
            high = mid
        if high - low <= 1e-12 * high:
            break
    return high


def _poisson_cdf(hits: int, mean: float) -> float:
    """P(X <= hits) for X ~ Poisson(mean)."""
    k = np.arange(hits + 1, dtype=np.float64)
    log_terms = k * math.log(mean) - mean - np.array([math.lgamma(x + 1) for x in k])
    return float(np.sum(np.exp(log_terms)))


def poisson_upper(hits: int, level: float = CI_LEVEL) -> float:
    """One-sided ``level`` exact upper bound on a Poisson mean seen ``hits`` times: the mean
    with P(X <= hits) = 1 - level (``-ln(1 - level)``, about 3, for none)."""
    hits = int(hits)
    if hits < 0:
        raise ValueError(f"need hits >= 0, got {hits}")
    if not (0.0 < level < 1.0):
        raise ValueError(f"level must be between 0 and 1 (exclusive), got {level!r}")
    alpha = 1.0 - level
    if hits == 0:
        return -math.log(alpha)
    low, high = float(hits), float(hits) + 10.0 * math.sqrt(hits) + 10.0
    for _ in range(200):  # bisection: the cdf decreases in the mean
        mid = 0.5 * (low + high)
        if _poisson_cdf(hits, mid) > alpha:
            low = mid
        else:
            high = mid
        if high - low <= 1e-12 * high:
            break
    return high


def _gamma_cdf(shape: float, x: float) -> float:
    """P(G <= x) for G ~ Gamma(shape, 1): the regularized lower incomplete gamma function,
    by its series below ``shape + 1`` and its continued fraction above (Press et al. 2007,
    section 6.2)."""
    if x <= 0.0:
        return 0.0
    log_front = -x + shape * math.log(x) - math.lgamma(shape)
    if x < shape + 1.0:
        term = total = 1.0 / shape
        denominator = shape
        for _ in range(100_000):
            denominator += 1.0
            term *= x / denominator
            total += term
            if abs(term) < abs(total) * 1e-15:
                break
        return min(1.0, total * math.exp(log_front))
    tiny = 1e-300  # modified Lentz
    b = x + 1.0 - shape
    c, d = 1.0 / tiny, 1.0 / b
    fraction = d
    for i in range(1, 100_000):
        a = -i * (i - shape)
        b += 2.0
        d = a * d + b
        d = tiny if abs(d) < tiny else d
        c = b + a / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        fraction *= d * c
        if abs(d * c - 1.0) < 1e-15:
            break
    return max(0.0, 1.0 - math.exp(log_front) * fraction)


def gamma_quantile(p: float, shape: float) -> float:
    """The ``p`` quantile of Gamma(shape, 1) (shape > 0, 0 < p < 1).

    Newton's method on the regularized incomplete gamma from the Wilson-Hilferty cube-root
    approximation, kept inside a bracket that bisection narrows whenever a step would leave
    it; to 1e-15 in probability or 1e-13 relative in x. For an integer ``shape = h + 1`` it
    is the exact Poisson upper end of ``h`` counts (Garwood 1936): ``gamma_quantile(level,
    h + 1) == poisson_upper(h, level)``."""
    if not (0.0 < p < 1.0):
        raise ValueError(f"p must be between 0 and 1 (exclusive), got {p!r}")
    if not (math.isfinite(shape) and shape > 0.0):
        raise ValueError(f"the shape must be finite and > 0, got {shape!r}")
    z = NormalDist().inv_cdf(p)
    cube = 1.0 - 1.0 / (9.0 * shape) + z / (3.0 * math.sqrt(shape))
    x = shape * cube**3 if cube > 0.0 else shape * p ** (1.0 / shape)
    low, high = 0.0, max(2.0 * x, shape + 10.0 * math.sqrt(shape) + 10.0)
    while _gamma_cdf(shape, high) < p:
        low, high = high, 2.0 * high
    for _ in range(200):
        error = _gamma_cdf(shape, x) - p
        if abs(error) < 1e-15:
            return x
        if error < 0.0:
            low = x
        else:
            high = x
        if high - low <= 1e-13 * high:
            break
        density = math.exp((shape - 1.0) * math.log(x) - x - math.lgamma(shape)) if x > 0 else 0
        step = x - error / density if density > 0.0 else -1.0
        x = step if low < step < high else 0.5 * (low + high)
    return 0.5 * (low + high)


def safe_upper(
    estimate: float,
    largest_release: float,
    variance: float = 0.0,
    level: float = CI_LEVEL,
) -> float:
    """A deliberately conservative upper end of a sum of nonnegative per-release parts, e.g. a
    section's risk (per year, the unit of every argument but ``level``; ``variance`` in its
    square); ADR 0013, point 6 (its measured misses and width).

    The risk is a sum over releases, ``y = sum_k x_k``, each ``x_k >= 0`` at most ``w =
    largest_release``: what one release can add (``N_i g(W, max V) / n``, g the exposure law
    at the plug-in width W: ``risk.qra.assessment.class_bounds``). Rare hits make y a
    right-skewed, Poisson-like sum, and a resampling of 20-60 batches misses its upper end
    more often than its nominal ``(1 - level) / 2``: a sample without the rare wide fronts is
    also one with a small spread. The bound here does not learn the skewness from the
    sample. It is the gamma upper limit of Fay & Feuer (1997) for a weighted sum of Poisson
    counts: a gamma of mean ``y + w`` and variance ``v + w^2`` ("one more event of the
    largest weight"), its ``1 - (1 - level) / 2`` quantile, exact (Garwood 1936) when every
    weight is w, and conservative in every published simulation for unequal weights
    (Fay & Feuer 1997; Fay & Kim 2017; Ng, Filardo & Zheng 2008). Fay & Feuer's variance is
    ``sum w_k^2 x_k``, not known here (the batches keep sums, not releases); it is at most
    ``w y`` (each ``w_k <= w``), and a larger variance only raises the limit, so ``v = max(w y,
    variance)``. With ``v = w y`` the limit is ``w Gamma^-1(y / w + 1)``: the exact Poisson
    upper end of ``y / w`` hits of the largest weight, times w (the exact bound's form, ADR
    0013, with the hits as much as they weigh). ``variance``, the design's unbiased
    variance of y from the batches, takes over where it is larger: a sum over classes or
    sections sharing releases (their covariance). Poisson-binomial hits (ADR 0013, point 5)
    are less spread than Poisson ones: on the safe side.

    Parameters
    ----------
    estimate : float
        y, the point estimate (>= 0; a negative value is read as 0).
    largest_release : float
        w, the largest contribution of one release to y (> 0; 0: no bound, y returned).
    variance : float
        The design's variance of y (>= 0), e.g. ``segment_bootstrap``'s from the batches.
    level : float
        The two-sided level of the interval whose upper end this is.

    Returns
    -------
    float
        The upper end, above y when w > 0 (at 95 %: ``3.69 w`` for y = 0).
    """
    if not (0.0 < level < 1.0):
        raise ValueError(f"level must be between 0 and 1 (exclusive), got {level!r}")
    w = float(largest_release)
    if not (math.isfinite(w) and w >= 0.0):
        raise ValueError(f"the largest one-release contribution must be >= 0, got {w!r}")
    y = max(float(estimate), 0.0)
    if w == 0.0:
        return y
    v = max(w * y, float(variance))
    y_star, v_star = y + w, v + w * w
    shape, scale = y_star * y_star / v_star, v_star / y_star
    return gamma_quantile(1.0 - (1.0 - level) / 2.0, shape) * scale


def stratified_upper(hits: int, effective: float, level: float = CI_LEVEL) -> float:
    """One-sided ``level`` upper bound on ``p = sum_s pi_s p_s`` from a stratified sample
    (``n_s`` trials of stratum s, ``hits`` in all; ADR 0017), safe under any allocation.

    ``effective = min_s n_s / pi_s`` (summed over the batches: each holds its strata at
    least that proportional sample). Given the strata and their random starts the hits are
    a Poisson-binomial sum of mean ``mu = sum_s n_s p_s >= effective p`` (the cells of each
    group of equal weight are permuted before the stratum's systematic pass,
    ``simulator.sources``: sampling without replacement; the one-release jitter of a group's
    count with the start is not covered, ADR 0017, point 6); a Poisson-binomial
    sum is less spread than a Poisson of its mean, so ``P(hits <= h) <= P(Poisson(mu) <=
    h)`` for h below mu - 1, which holds at the bound (the Poisson bound exceeds h by at
    least 1.6). Hence ``poisson_upper(hits) / effective`` covers p with probability at least
    ``level`` for every ``p_s``. It is above ``exact_upper(hits, n)`` of a proportional
    sample of the same size (the Poisson bound is the binomial's limit from above, and
    ``effective <= n``): the price of an unequal allocation for the bound."""
    if not (math.isfinite(effective) and effective >= 0):
        raise ValueError(f"the effective sample size must be >= 0, got {effective!r}")
    if effective <= 0:
        return 1.0
    return min(1.0, poisson_upper(hits, level) / float(effective))


def segment_bootstrap(
    series: Sequence[tuple[np.ndarray, np.ndarray]],
    groups: Sequence[Sequence[int]],
    n_boot: int = CI_RESAMPLES,
    seed: int = 0,
    level: float = CI_LEVEL,
    largest_release: Sequence[float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Percentile intervals of sums of batch means, each part with all the batches it has.

    The parts (the classes of a configuration) share their batch indices: batch b of one class
    and of another are the same releases (dependent), and a class stopped at an earlier round
    holds a prefix of another's batches. The batch indices are cut into *segments* at the
    distinct batch counts ``m_(1) < m_(2) < ...`` (segment s: ``[m_(s-1), m_(s))``); a
    resample draws indices with replacement within each segment, the same draws for every part
    that has the segment, and each part's resampled mean (releases-weighted) uses its own
    segments. A group's resampled value is the sum of its parts' means. Nothing is truncated:
    every part uses all its batches, and the joint draws keep the dependence between parts.
    The percentile interval is then widened about the estimate for the few batches
    (``_small_sample_factor``: the resampling's (n - 1) / n variance and Student's tail) and
    united with the bootstrap-t interval. With ``largest_release`` the upper end is also at
    least :func:`safe_upper` of the group (the largest of its parts' one-release
    contributions, and the batches' unbiased variance): the bootstraps alone miss the upper
    end of a right-skewed sum more often than ``(1 - level) / 2`` (ADR 0013, point 6).

    Parameters
    ----------
    series : sequence of (releases, values), each an array of shape (m_j,)
        Per part, its batches in release order: releases per batch (> 0) and the value (e.g.
        the class risk, per year) computed from that batch alone. ``m_j = 0``: the part has no
        batch (it adds 0).
    groups : sequence of sequences of int
        The parts summed in each group (indices into ``series``).
    n_boot, seed, level
        Resamples, seed of the draws (reproducible) and coverage.
    largest_release : sequence of float, optional
        Per part, the most one release can add to its estimate (same unit as the values,
        >= 0); None: the bootstrap intervals alone.

    Returns
    -------
    (low, high) : ndarrays of shape (n_groups,)
        NaN for a group none of whose parts has two batches (no spread to learn from).
    """
    lengths = [len(values) for _, values in series]
    longest = max(lengths, default=0)
    n_boot = int(n_boot)
    edges = [0] + sorted(set(m for m in lengths if m > 0))
    times_picked = _segment_draws(edges, longest, n_boot, seed)
    means = np.zeros((n_boot, len(series)))
    for j, (releases, values) in enumerate(series):
        m = lengths[j]
        if m == 0:
            continue
        w = np.asarray(releases, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        picked = times_picked[:, :m]
        means[:, j] = (picked @ (w * v)) / (picked @ w)
    tail = (1.0 - level) / 2.0
    low = np.full(len(groups), np.nan)
    high = np.full(len(groups), np.nan)
    for g, parts in enumerate(groups):
        parts = list(parts)
        if not any(lengths[j] >= 2 for j in parts):
            continue
        total = means[:, parts].sum(axis=1)
        lo, hi = np.quantile(total, [tail, 1.0 - tail])
        center = sum(_mean(*series[j]) for j in parts if lengths[j])
        influence = _influence([series[j] for j in parts], longest)
        factor = _small_sample_factor(influence, edges, level)
        low[g] = center - factor * (center - lo)
        high[g] = center + factor * (hi - center)
        variance = _sample_variance(influence, edges)
        studentized = _bootstrap_t(total, center, influence, times_picked, edges, level, variance)
        if studentized is not None:  # the union: on the safe side of both
            low[g], high[g] = min(low[g], studentized[0]), max(high[g], studentized[1])
        if largest_release is not None:  # and of the skewed sum's bound (safe_upper)
            largest = max(float(largest_release[j]) for j in parts)
            high[g] = max(high[g], safe_upper(center, largest, float(variance), level))
    return low, high


def _segment_draws(edges: list[int], longest: int, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, longest) times each batch index is drawn per resample: with replacement
    within each segment ``[edges[s], edges[s + 1])`` (see :func:`segment_bootstrap`)."""
    rng = np.random.default_rng(seed)
    times_picked = np.zeros((n_boot, longest))
    rows = np.arange(n_boot)[:, None] * longest
    for first, end in zip(edges[:-1], edges[1:], strict=True):
        picks = rng.integers(first, end, size=(n_boot, end - first))
        # times each index is drawn, per resample (a count: bincount, not np.add.at's loop)
        flat = np.bincount((rows + picks).ravel(), minlength=n_boot * longest)
        times_picked += flat.reshape(n_boot, longest)
    return times_picked


def _influence(series, longest: int) -> np.ndarray:
    """Per batch index b, the sum's linearised influence ``y_b = sum_j w_jb (v_jb - mean_j) /
    W_j`` over the parts that have batch b."""
    influence = np.zeros(longest)
    for releases, values in series:
        m = len(values)
        if m == 0:
            continue
        w = np.asarray(releases, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
        influence[:m] += w * (v - _mean(w, v)) / np.sum(w)
    return influence


def _segment_variance(first_moment, second_moment, edges):
    """The unbiased variance of the sum, ``sum_s n_s^2 / (n_s - 1) var_s(y)``, from each
    segment's sums of ``y`` and ``y^2`` (arrays over resamples, or floats)."""
    total = 0.0
    for s, (first, end) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        n_s = end - first
        if n_s < 2:
            continue
        spread = second_moment[s] / n_s - (first_moment[s] / n_s) ** 2
        total = total + n_s * n_s / (n_s - 1) * np.maximum(spread, 0.0)
    return total


def _sample_variance(influence: np.ndarray, edges: list[int]) -> float:
    """The unbiased variance of the sum's estimate from its batches' influence (the square
    of the bootstrap-t's standard error)."""
    segments = list(zip(edges[:-1], edges[1:], strict=True))
    return float(
        _segment_variance(
            [float(np.sum(influence[a:b])) for a, b in segments],
            [float(np.sum(influence[a:b] ** 2)) for a, b in segments],
            edges,
        )
    )


def _bootstrap_t(total, center, influence, times_picked, edges, level, variance):
    """The studentized (bootstrap-t) interval, or None when too few resamples have a spread.

    The percentile interval of a mean of right-skewed batch risks (rare hits, wide fronts)
    misses high more often than low: a resample with few hits is also one with a small
    spread. Studentizing each resample by its own standard error corrects that (Efron &
    Tibshirani 1993, ch. 12)."""
    segments = list(zip(edges[:-1], edges[1:], strict=True))
    first = [times_picked[:, a:b] @ influence[a:b] for a, b in segments]
    second = [times_picked[:, a:b] @ influence[a:b] ** 2 for a, b in segments]
    resampled_se = np.sqrt(_segment_variance(first, second, edges))
    se = math.sqrt(variance)  # the sample's own (``_segment_variance`` of ``influence``)
    if se <= 0.0:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (total - center) / resampled_se
    t = t[np.isfinite(t)]
    tail = (1.0 - level) / 2.0
    if t.size < (1.0 - tail / 2.0) * len(total):
        return None
    t_low, t_high = np.quantile(t, [tail, 1.0 - tail])
    return center - t_high * se, center - t_low * se


def _mean(releases, values) -> float:
    w = np.asarray(releases, dtype=np.float64)
    return float(np.sum(w * np.asarray(values, dtype=np.float64)) / np.sum(w))


def _small_sample_factor(influence: np.ndarray, edges: list[int], level: float) -> float:
    """How much to widen a percentile interval of few batches about its centre (>= 1).

    Resampling n_s batches of a segment with replacement gives a variance (n_s - 1) / n_s
    times too small and a normal, not a Student, tail: with 10 batches a 95 % percentile
    interval covers about 90 %. The sum's linearised influence per batch ``y_b``
    (``_influence``) gives the bootstrap's variance ``sum_s n_s var_s(y)`` (divisor n_s) and
    the unbiased one ``sum_s n_s^2 / (n_s - 1) var_s(y)``; their ratio, times the Student
    quantile (Satterthwaite degrees of freedom) over the normal one, is the factor (an
    "expanded percentile" interval)."""
    boot = unbiased = 0.0
    pieces = []
    for first, end in zip(edges[:-1], edges[1:], strict=True):
        n_s = end - first
        if n_s < 2:
            continue
        spread = float(np.var(influence[first:end]))  # divisor n_s
        boot += n_s * spread
        share = n_s * n_s / (n_s - 1) * spread
        unbiased += share
        pieces.append((share, n_s - 1))
    if boot <= 0.0:
        return 1.0
    dof = unbiased**2 / sum(u * u / d for u, d in pieces if u > 0)
    normal = NormalDist().inv_cdf(0.5 + level / 2.0)
    return math.sqrt(unbiased / boot) * _student_quantile(0.5 + level / 2.0, dof) / normal


def _student_quantile(p: float, dof: float) -> float:
    """Student's t quantile (Cornish-Fisher expansion in 1/dof, within 1 % for dof >= 3;
    exact for dof 1 and 2, the smallest taken)."""
    if dof < 1.5:
        return math.tan(math.pi * (p - 0.5))
    if dof < 3.0:
        return (2 * p - 1) / math.sqrt(2 * p * (1 - p))
    z = NormalDist().inv_cdf(p)
    return (
        z
        + (z**3 + z) / (4 * dof)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * dof**3)
    )


def resolved(hits: int, batches: int | None = None, min_hits: int = MIN_HITS) -> bool:
    """Whether a part's batches are trusted (``bounded_interval``): at least ``min_hits``
    hits and (when known) two batches. An unresolved part is bounded by its exact bound, not
    by the bootstrap or :func:`safe_upper`."""
    return hits >= min_hits and (batches is None or batches >= 2)


def bounded_interval(
    estimate: float,
    parts: Sequence[tuple[int, int, float] | tuple[int, int, float, int]],
    low: float,
    high: float,
    min_hits: int = MIN_HITS,
) -> dict:
    """The interval and bound shown for a sum of parts (a class, a section, a site; ADR 0013).

    Parameters
    ----------
    estimate : float
        The pooled point estimate of the sum (per year).
    parts : sequence of (hits, releases, exact bound[, batches])
        Per part: releases that reached (f >= 1), releases simulated, its exact one-sided 95 %
        upper bound on the risk (per year) and, optionally, its number of batches.
    low, high : float
        The joint bootstrap interval of the sum's resolved parts (``segment_bootstrap``; NaN:
        none; the unresolved parts are not resampled: ``risk.qra.assessment.CiBatch``).
    min_hits : int
        Parts with fewer hits (or fewer than two batches) add their exact bound to the upper
        end.

    Returns
    -------
    dict
        ``hits`` (summed), ``n_releases`` (the fewest of the parts), ``ci_low``, ``ci_high``,
        ``upper_bound`` (= ``ci_high``) and ``bounded`` (nothing seen: show "< upper_bound").
        The upper end is ``high + the exact bounds of the unresolved parts`` (fewer than
        ``min_hits`` hits, or fewer than two batches: no spread to bootstrap): the bootstrap
        over batches that saw a handful of hits understates the tail (with 1-2 hits it is
        below the exact Poisson bound). Each exact bound is one-sided 95 % in its part's
        P(X:D) (and a plug-in in W: ``risk.qra.assessment.class_bounds``), so the guarantee
        of the sum is a union bound: with k unresolved parts, P(sum <= upper end) >= 1 -
        0.025 - 0.05 k (the bootstrap's upper tail and each exact bound's miss), not 95 %
        per part "whatever the rest does". In practice it is conservative: the resolved
        parts' bootstrap end and the unresolved parts' bounds are each well above their
        value at once (``tests/risk/qra/test_coverage.py``). Without any bootstrap (no part
        with two batches) the interval is ``[0, sum of the exact bounds]``: >= 1 - 0.05 k.
    """
    hits = sum(int(part[0]) for part in parts)
    releases = min((int(part[1]) for part in parts), default=0)
    unresolved = [
        float(part[2])
        for part in parts
        if not resolved(part[0], part[3] if len(part) > 3 else None, min_hits)
    ]
    if not (math.isfinite(low) and math.isfinite(high)):
        low = high = 0.0
    # a risk is >= 0: a bootstrap-t low end below 0 says only that 0 is not excluded
    low = max(0.0, min(float(low), estimate))
    high = max(float(high), estimate) + math.fsum(unresolved)
    return {
        "hits": hits,
        "n_releases": releases,
        "ci_low": low,
        "ci_high": high,
        "upper_bound": high,
        "bounded": hits == 0 and high > 0,
    }
