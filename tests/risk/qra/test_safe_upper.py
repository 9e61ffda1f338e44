"""The safe-side upper end of the QRA's intervals (ADR 0013, point 6).

The joint batch bootstrap (``segment_bootstrap``: an expanded percentile interval united
with the bootstrap-t one) missed the upper end of a right-skewed sum of rare hits more often
than its nominal 2.5 %. ``safe_upper`` is the bound its upper end now never goes below. Pure
and fast (no database): the bound's own arithmetic against the exact Poisson bound and an
exact coverage computation, then a synthetic section of known risk (as
``tests/risk/qra/test_coverage.py``: 40 cells, the real allocation ``release_cells``, batches
of 100, the real interval code) whose fronts have a heavy right tail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from risk.qra.uncertainty import (
    MIN_HITS,
    bounded_interval,
    exact_upper,
    gamma_quantile,
    poisson_upper,
    safe_upper,
    segment_bootstrap,
)
from simulator import release_cells

VISITORS, PERSON_M, SPEED_KMH = 1400.0, 0.5, 4.5
BATCH, BATCHES, FREQUENCY = 100, 30, 2.0  # N_i, events/yr


def test_the_gamma_quantile_is_the_exact_poisson_bound_at_integer_shapes():
    for hits in (0, 1, 2, 9, 45, 300):
        for level in (0.95, 0.975):
            assert gamma_quantile(level, hits + 1) == pytest.approx(
                poisson_upper(hits, level), rel=1e-9
            )
    # Gamma(1) is the exponential: its p quantile is -ln(1 - p)
    assert gamma_quantile(0.975, 1.0) == pytest.approx(-math.log(0.025), rel=1e-12)
    assert gamma_quantile(0.5, 1e6) == pytest.approx(1e6 - 1.0 / 3.0, abs=1e-3)
    with pytest.raises(ValueError):
        gamma_quantile(1.0, 2.0)
    with pytest.raises(ValueError):
        gamma_quantile(0.5, 0.0)


def test_the_safe_upper_end_is_garwoods_bound_when_every_hit_weighs_the_largest():
    # h hits of weight w (per year): the exact Poisson upper end of h at 97.5 %, times w
    w = 3e-6
    for hits in (0, 1, 4, 12, 40):
        assert safe_upper(hits * w, w) == pytest.approx(w * poisson_upper(hits, 0.975), rel=1e-9)
    # a larger variance (shared releases) raises it; below w y it changes nothing
    assert safe_upper(40 * w, w, variance=400 * w * w) > safe_upper(40 * w, w)
    assert safe_upper(40 * w, w, variance=1e-3 * w * w) == safe_upper(40 * w, w)
    # nothing to weigh: the estimate itself (and never below 0)
    assert safe_upper(2e-5, 0.0) == 2e-5 and safe_upper(-1e-7, 0.0) == 0.0
    with pytest.raises(ValueError):
        safe_upper(1e-5, -1e-6)


@pytest.mark.parametrize("weight", [1.0, 0.75, 0.5, 0.3])
def test_the_safe_upper_end_covers_a_poisson_sum_of_hits_lighter_than_the_largest(weight):
    # y = c X, X ~ Poisson(mu / c), every hit of weight c <= w = 1: the miss P(mu > bound(y))
    # summed exactly over X, on a grid of true means mu (in units of w); at c = 1 it is the
    # exact (Garwood) bound, which misses at most 2.5 % at every mu
    top = int(60 / weight + 12 * math.sqrt(60 / weight) + 30)
    counts = np.arange(top)
    bounds = np.array([safe_upper(weight * k, 1.0) for k in counts])
    log_factorial = np.array([math.lgamma(k + 1.0) for k in counts])
    worst = 0.0
    for mu in np.geomspace(0.05, 60.0, 400):
        lam = mu / weight
        pmf = np.exp(counts * math.log(lam) - lam - log_factorial)
        worst = max(worst, float(pmf[bounds < mu].sum()))
    assert worst <= 0.025 + 1e-9, worst


def _exposure(width_m):
    """Eq. 4.23 written out (the truth must not move with the code it tests)."""
    return np.minimum(1.0, VISITORS * (np.asarray(width_m) + PERSON_M) / (24_000.0 * SPEED_KMH))


def _model(fronts: str, seed: int = 2024, cells: int = 40):
    """40 cells whose reach probability is small (0-3 %: a batch of 100 has 0-3 hits, the
    batch risks are right-skewed), with fronts 0.5-8 m wide (``"uniform"``, the widths of
    ``test_coverage``) or with a heavy right tail (``"heavy"``: lognormal, median 2 m, sigma
    1; a few cells send 10-20 m fronts, rarely drawn in 30 batches)."""
    rng = np.random.default_rng(seed)
    weights = rng.uniform(0.1, 2.0, cells)
    reach = rng.uniform(0.0, 0.03, cells)
    if fronts == "heavy":
        width = np.minimum(60.0, np.exp(rng.normal(math.log(2.0), 1.0, cells)))
    else:
        width = rng.uniform(0.5, 8.0, cells)
    truth = FREQUENCY * float(np.sum(weights / weights.sum() * reach * _exposure(width)))
    return weights, reach, _exposure(width), truth


def _section(seed: int, weights, reach, exposure):
    """One replicate's batch risks (per year), hits, exact bound and the most one release
    adds (the plug-in: the widest front seen, as the test's exact bound reads it)."""
    n = BATCH * BATCHES
    cells = release_cells(weights, 0, n, batch_size=BATCH, seed=seed)
    hit = np.random.default_rng(seed + 10_000).random(n) < reach[cells]
    seen = exposure[cells][hit]
    risks = FREQUENCY * (hit * exposure[cells]).reshape(BATCHES, BATCH).sum(axis=1) / BATCH
    widest = float(seen.max()) if seen.size else float(exposure.max())
    bound = FREQUENCY * exact_upper(seen.size, n) * widest
    return risks, seen.size, bound, FREQUENCY * widest / n


@pytest.mark.parametrize(
    "fronts, hard",
    [
        # the bootstrap alone misses 5.8 % of 1,000 here, more than 3 sd (0.49 %) above 2.5 %:
        # this case fails without the safe-side bound; with it, 1.4 %
        ("heavy", True),
        # rare hits (0-3 a batch) and 0.5-8 m fronts: 3.4 % alone, 0.6 % with it
        ("uniform", False),
    ],
)
def test_the_upper_end_misses_at_most_its_share_on_right_skewed_batch_risks(fronts, hard):
    weights, reach, exposure, truth = _model(fronts)
    replicates = 1000
    misses = {"bootstrap": 0, "shown": 0}
    half = {"bootstrap": 0.0, "shown": 0.0}
    low_misses = 0
    for r in range(replicates):
        risks, hits, bound, largest = _section(r, weights, reach, exposure)
        assert hits >= MIN_HITS  # the bootstrap's regime, not the exact bound's
        series = [(np.full(BATCHES, float(BATCH)), risks)]
        estimate = float(risks.mean())
        for name, weight in (("bootstrap", None), ("shown", [largest])):
            low, high = segment_bootstrap(series, [[0]], seed=r, largest_release=weight)
            shown = bounded_interval(estimate, [(hits, BATCH * BATCHES, bound)], low[0], high[0])
            misses[name] += truth > shown["ci_high"]
            half[name] += shown["ci_high"] - estimate
        low_misses += truth < shown["ci_low"]
    sd = math.sqrt(replicates * 0.025 * 0.975)
    if hard:
        assert misses["bootstrap"] > 0.025 * replicates + 3 * sd, misses
    assert misses["shown"] <= 0.025 * replicates, misses
    assert low_misses <= 0.025 * replicates + 3 * sd  # the low end is not changed
    # the price: the upper half-width 1.25 (uniform) to 1.5 (heavy) times the bootstrap's
    assert half["shown"] < 1.6 * half["bootstrap"], half


def test_the_qra_puts_the_bound_under_the_upper_end_of_resolved_parts_only():
    # ``CiBatch`` (what every QRA view runs): a class with enough hits gets the safe-side
    # bound of its largest one-release contribution; a class with fewer than MIN_HITS hits is
    # bounded by its exact bound instead (not both); a section, by its resolved classes'
    from risk.qra.assessment import CiBatch

    weights, reach, exposure, _ = _model("uniform")
    risks, hits, bound, largest = _section(3, weights, reach, exposure)
    rare = np.zeros(BATCHES)
    rare[[4, 17]] = 2e-6  # two hits
    n = np.full(BATCHES, float(BATCH))
    batch = CiBatch()
    often = batch.part(n, risks, hits, BATCH * BATCHES, bound, largest)
    seldom = batch.part(n, rare, 2, BATCH * BATCHES, 5e-5, 0.1)
    entries = {"often": {"risk": risks.mean()}, "seldom": {"risk": rare.mean()}}
    section = {"total_risk": risks.mean() + rare.mean()}
    batch.group(entries["often"], [often])
    batch.group(entries["seldom"], [seldom])
    batch.group(section, [often, seldom])
    batch.run()
    alone = segment_bootstrap([(n, risks), (n, rare)], [[0], [1], [0, 1]])[1]
    assert hits >= MIN_HITS
    assert entries["often"]["ci_high"] > alone[0]
    assert entries["often"]["ci_high"] >= safe_upper(risks.mean(), largest) * (1 - 1e-12)
    # 0.1 /yr a release would swamp everything: it is not used, and nor is the bootstrap of
    # its two hits: the exact bound is added to the estimate
    assert alone[1] > rare.mean()
    assert entries["seldom"]["ci_high"] == pytest.approx(rare.mean() + 5e-5)
    assert entries["seldom"]["unresolved_parts"] == 1 and section["unresolved_parts"] == 1
    # the section: its resolved class's bootstrap and bound, plus the few-hit class's bound
    assert section["ci_high"] >= safe_upper(risks.mean(), largest) + 5e-5 - 1e-12
    assert section["ci_high"] >= section["total_risk"] + 5e-5
    assert section["ci_high"] < 0.1
