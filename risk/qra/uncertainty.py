"""Confidence intervals of a risk from the spread between simulation chunks (bootstrap).

Pure functions, no Django. Monte Carlo (sampling) uncertainty only: N_i, V and the simulator
parameters are taken as exact.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["CI_LEVEL", "CI_RESAMPLES", "ConfidenceInterval", "bootstrap_ci", "bootstrap_many"]

#: Bootstrap resamples of the QRA's confidence intervals (fixed seed: reproducible intervals).
CI_RESAMPLES = 1000
CI_LEVEL = 0.95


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
