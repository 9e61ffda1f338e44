"""Coverage of the QRA's intervals on a synthetic model whose risk is known exactly (ADR 0013).

Pure and fast: no database. A source of 40 cells (weights, reach probabilities and affected
widths drawn once) feeds releases allocated by the real allocation
(``simulator.release_cells``); two classes share the releases (common random numbers: one
uniform per release decides both classes' hits) and stopped at different rounds (40 and 10
batches of 100). Each replicate runs the real interval code (``segment_bootstrap``, with
each class's largest one-release contribution for the safe-side upper end, then
``bounded_interval``) on the batch risks, exactly as ``risk.qra.assessment`` builds them.
"""

from __future__ import annotations

import numpy as np
import pytest

from risk.qra.uncertainty import MIN_HITS, bounded_interval, exact_upper, segment_bootstrap
from simulator import release_cells

VISITORS, PERSON_M, SPEED_KMH = 1400.0, 0.5, 4.5
BATCH = 100
REPLICATES = 200


def _model(seed: int = 2024, cells: int = 40):
    rng = np.random.default_rng(seed)
    weights = rng.uniform(0.1, 2.0, cells)
    reach = {"small": rng.uniform(0.0, 0.06, cells), "large": rng.uniform(0.05, 0.6, cells)}
    width = rng.uniform(0.5, 8.0, cells)  # m, the front of a reach from that cell
    frequency = {"small": 2.0, "large": 0.05}  # N_i, events/yr
    return weights, reach, width, frequency


def _exposure(width_m):
    """Eq. 4.23 written out here (the model's truth must not move when the QRA's exposure
    does): min(1, f_p (W + l_p) / (24 x 1000 v_p))."""
    width = np.atleast_1d(np.asarray(width_m, dtype=np.float64))
    return np.minimum(1.0, VISITORS * (width + PERSON_M) / (24_000.0 * SPEED_KMH))


def _truth(weights, reach, width, frequency):
    """R_i = N_i sum_c (w_c / W) q_ic P(T/X)(W_c) (V = 1), and the section total."""
    share = weights / weights.sum()
    e = _exposure(width)
    risks = {name: frequency[name] * float(np.sum(share * reach[name] * e)) for name in reach}
    return risks, sum(risks.values())


def _replicate(seed, weights, reach, width, frequency, batches):
    """One replicate: per class (batch releases, batch risks, hits, releases, exact bound,
    the most one release adds: N_i P(T/X)(widest seen) / n, the exact bound's plug-in)."""
    n = BATCH * max(batches.values())
    cells = release_cells(weights, 0, n, batch_size=BATCH, seed=seed)
    uniform = np.random.default_rng(seed + 10_000).random(n)  # common to both classes
    e_cell = _exposure(width)[cells]
    out = {}
    for name, m in batches.items():
        hit = uniform[: m * BATCH] < reach[name][cells[: m * BATCH]]
        # a batch's risk: N_i (hits / n) P(T/X)(mean width of its hits), affine in W below
        # the cap, so = N_i / n sum over hits of P(T/X)(W_hit)
        per_batch = (hit * e_cell[: m * BATCH]).reshape(m, BATCH).sum(axis=1)
        risks = frequency[name] * per_batch / BATCH
        hits = int(hit.sum())
        seen = e_cell[: m * BATCH][hit].max() if hits else _exposure(width.max())[0]
        bound = frequency[name] * exact_upper(hits, m * BATCH) * seen
        largest = frequency[name] * seen / (m * BATCH)
        out[name] = (np.full(m, float(BATCH)), risks, hits, m * BATCH, bound, largest)
    return out


def test_the_section_interval_covers_the_true_risk_95_percent():
    weights, reach, width, frequency = _model()
    risks, total = _truth(weights, reach, width, frequency)
    batches = {"small": 40, "large": 10}
    covered, high_misses, estimates = 0, 0, []
    for r in range(REPLICATES):
        parts = _replicate(r, weights, reach, width, frequency, batches)
        names = list(parts)
        series = [(parts[k][0], parts[k][1]) for k in names]
        largest = [parts[k][5] for k in names]
        low, high = segment_bootstrap(series, [[0, 1]], seed=r, largest_release=largest)
        estimate = sum(float(np.mean(parts[k][1])) for k in names)  # pooled (equal batches)
        facts = [(parts[k][2], parts[k][3], parts[k][4]) for k in names]
        assert all(h >= MIN_HITS for h, _, _ in facts)  # the bootstrap alone is tested here
        shown = bounded_interval(estimate, facts, low[0], high[0])
        covered += shown["ci_low"] <= total <= shown["ci_high"]
        high_misses += total > shown["ci_high"]
        estimates.append(estimate)
    estimates = np.array(estimates)
    se = estimates.std(ddof=1) / np.sqrt(REPLICATES)
    # powered: a 10 % bias would be more than 3 standard errors away
    assert 3 * se < 0.1 * total
    assert abs(estimates.mean() - total) < 3 * se
    # 95 +- 3 % coverage (the binomial sd of 200 replicates is 1.5 %)
    assert 0.92 * REPLICATES <= covered <= 0.98 * REPLICATES, covered


def test_truncating_the_longer_class_loses_coverage():
    # the old interval: every class cut to the fewest batches (10) while the point estimate
    # pools all 40; the check above would have caught it
    weights, reach, width, frequency = _model()
    _, total = _truth(weights, reach, width, frequency)
    batches = {"small": 40, "large": 10}
    widths_full, widths_cut = [], []
    for r in range(40):
        parts = _replicate(r, weights, reach, width, frequency, batches)
        full = segment_bootstrap([(p[0], p[1]) for p in parts.values()], [[0, 1]], seed=r)
        cut = segment_bootstrap([(p[0][:10], p[1][:10]) for p in parts.values()], [[0, 1]])
        widths_full.append(full[1][0] - full[0][0])
        widths_cut.append(cut[1][0] - cut[0][0])
    assert total > 0
    # the small class's 40 batches tighten its part: the full interval is narrower on average
    assert np.mean(widths_full) < np.mean(widths_cut)


@pytest.mark.parametrize("p_reach", [1e-3, 3e-3])
def test_the_exact_bound_covers_a_rare_reach(p_reach):
    # few hits (about 2 and 6 in 2,000 releases): the one-sided exact bound covers >= 95 %
    rng = np.random.default_rng(7)
    cells = 30
    weights = rng.uniform(0.2, 2.0, cells)
    q = rng.uniform(0.0, 2 * p_reach, cells)
    q *= p_reach / float(np.sum(weights / weights.sum() * q))  # the mixture's P(X:D) is p
    n, replicates, frequency, e = 2000, 600, 5.0, _exposure(3.0)[0]
    truth = frequency * p_reach * e
    covered = few = 0
    for r in range(replicates):
        allocated = release_cells(weights, 0, n, batch_size=BATCH, seed=50_000 + r)
        hit = np.random.default_rng(r).random(n) < q[allocated]
        hits = int(hit.sum())
        few += hits < MIN_HITS
        bound = frequency * exact_upper(hits, n) * e
        risks = frequency * e * hit.reshape(-1, BATCH).sum(axis=1) / BATCH
        low, high = segment_bootstrap(
            [(np.full(n // BATCH, float(BATCH)), risks)], [[0]], n_boot=200, seed=r
        )
        shown = bounded_interval(float(risks.mean()), [(hits, n, bound)], low[0], high[0])
        covered += truth <= shown["ci_high"]
    assert few > 0.9 * replicates  # the few-hit regime is what is tested
    sd = np.sqrt(replicates * 0.95 * 0.05)
    assert covered >= 0.95 * replicates - 3 * sd, covered


def _presence(width_m, trips: float = 250.0):
    """The individual's presence probability written out here (as ``_exposure``):
    min(1, n_t (W + l_p) / (365 x 24 x 1000 v_p))."""
    width = np.atleast_1d(np.asarray(width_m, dtype=np.float64))
    return np.minimum(1.0, trips * (width + PERSON_M) / (8760.0 * 1000.0 * SPEED_KMH))


def _individual_replicates(replicates: int = REPLICATES):
    """The true individual risk N_i sum_c (w_c / W) q_ic V p(W_c) of the model's section, and
    per replicate (the shown interval, ``bounded_interval``'s dict with ``individual_risk``
    keys as ``risk.qra.assessment`` names them; the pooled estimate): the same batch machinery
    as the risk (``CiBatch`` resamples its series with the risk's draws), another affine law
    of W."""
    weights, reach, width, frequency = _model()
    share = weights / weights.sum()
    presence = _presence(width)
    total = sum(frequency[k] * float(np.sum(share * reach[k] * presence)) for k in reach)
    batches = {"small": 40, "large": 10}
    out = []
    for r in range(replicates):
        n = BATCH * max(batches.values())
        cells = release_cells(weights, 0, n, batch_size=BATCH, seed=r)
        uniform = np.random.default_rng(r + 10_000).random(n)
        series, facts, largest, estimate = [], [], [], 0.0
        for name, m in batches.items():
            hit = uniform[: m * BATCH] < reach[name][cells[: m * BATCH]]
            values = presence[cells[: m * BATCH]]
            risks = frequency[name] * (hit * values).reshape(m, BATCH).sum(axis=1) / BATCH
            hits = int(hit.sum())
            seen = values[hit].max() if hits else _presence(width.max())[0]
            series.append((np.full(m, float(BATCH)), risks))
            facts.append((hits, m * BATCH, frequency[name] * exact_upper(hits, m * BATCH) * seen))
            largest.append(frequency[name] * seen / (m * BATCH))
            estimate += float(np.mean(risks))
        low, high = segment_bootstrap(series, [[0, 1]], seed=r, largest_release=largest)
        shown = bounded_interval(estimate, facts, low[0], high[0])
        entry = {
            "individual_risk": estimate,
            "individual_risk_ci_low": shown["ci_low"],
            "individual_risk_ci_high": shown["ci_high"],
            "individual_risk_upper_bound": shown["upper_bound"],
            "bounded": shown["bounded"],
        }
        out.append((entry, estimate))
    return total, out


def test_the_individual_risk_interval_covers_the_true_individual_risk_95_percent():
    total, replicates = _individual_replicates()
    covered = sum(
        e["individual_risk_ci_low"] <= total <= e["individual_risk_ci_high"] for e, _ in replicates
    )
    high_misses = sum(total > e["individual_risk_ci_high"] for e, _ in replicates)
    estimates = np.array([estimate for _, estimate in replicates])
    se = estimates.std(ddof=1) / np.sqrt(REPLICATES)
    assert 3 * se < 0.1 * total and abs(estimates.mean() - total) < 3 * se
    assert 0.92 * REPLICATES <= covered <= 0.98 * REPLICATES, covered
    assert high_misses <= 0.025 * REPLICATES, high_misses


#: (lower line, upper line) as multiples of the true individual risk, and the zones that are
#: true there (``risk.qra.acceptability``): every other zone but "straddles" is a wrong claim.
#: A line 0.1 % from the truth: a wrong side is then as likely as the interval's miss on that
#: side, the hardest case (with the line 10 % away the interval, about [0.83, 1.25] x the
#: truth here, never missed by that much and a reading biased 10 % inward passed).
SIDES = [
    pytest.param(0.999, 1e3, {"between"}, id="truth just above the lower line"),
    pytest.param(1.001, 1e3, {"below"}, id="truth just below the lower line"),
    pytest.param(1e-3, 0.999, {"above"}, id="truth just above the upper line"),
    pytest.param(1e-3, 1.001, {"between"}, id="truth just below the upper line"),
]


@pytest.mark.parametrize(("lower", "upper", "true_zones"), SIDES)
def test_the_side_of_the_lines_is_claimed_wrongly_at_most_as_often_as_the_interval_misses(
    lower, upper, true_zones
):
    # a wrong side needs the interval to miss the truth on that side (2.5 % each, the upper
    # end safe-sided, ADR 0013): checked replicate by replicate, and the rate at most 2.5 %
    # + 3 binomial sd
    from risk.core.rounds import StopRule
    from risk.qra.acceptability import acceptability

    total, replicates = _individual_replicates()
    rule = StopRule(lower_line=lower * total, upper_line=upper * total)
    wrong = 0
    for entry, _ in replicates:
        read = acceptability(entry, rule)
        if read["zone"] in true_zones | {"straddles"}:
            continue
        wrong += 1
        low, high = read["interval"]
        # the claim's side: below a line off the high end, above one off the low end
        assert high < total or low > total, (read, total)
    limit = 0.025 * REPLICATES + 3 * np.sqrt(REPLICATES * 0.025 * 0.975)
    assert wrong <= limit, wrong


@pytest.mark.parametrize("factor", [1.5, 3.0])
def test_the_side_of_lines_clear_of_the_interval_is_decided(factor):
    # the model's interval is about [0.83, 1.25] x the truth (the upper end safe-sided): lines
    # a factor of 1.5 or 3 from the truth lie outside it nearly always, and must be decided
    from risk.core.rounds import StopRule
    from risk.qra.acceptability import acceptability

    total, replicates = _individual_replicates()
    rule = StopRule(lower_line=total / factor, upper_line=factor * total)
    zones = [acceptability(entry, rule)["zone"] for entry, _ in replicates]
    assert zones.count("between") >= 0.95 * REPLICATES, sorted(set(zones))
    below = [acceptability(entry, StopRule(lower_line=factor * total, upper_line=1.0))["zone"]
             for entry, _ in replicates]
    assert below.count("below") + below.count("negligible") >= 0.95 * REPLICATES


def test_a_section_with_a_few_hit_class_keeps_its_levels_through_the_qra():
    # ``CiBatch`` (what the QRA runs) on a section of a resolved class and one seen about
    # once in 4,000 releases: the bootstrap resamples the resolved class alone and the rare
    # one adds its exact bound. The upper end holds the union bound's level (a high-end
    # claim is right with at least 1 - 0.025 - 0.05 k, k = 1 here: ADR 0017 point 9) and the
    # low end its 97.5 %
    from risk.qra.assessment import CiBatch

    weights, reach, width, frequency = _model()
    reach = {"small": reach["small"], "large": reach["large"] * 5e-4}  # p ~ 1.6e-4
    frequency = {"small": frequency["small"], "large": 100.0}  # a fifth of the total
    risks, total = _truth(weights, reach, width, frequency)
    assert 0.1 < risks["large"] / total < 0.4
    batches = {"small": 40, "large": 40}
    high_misses = low_misses = few = 0
    for r in range(REPLICATES):
        parts = _replicate(r, weights, reach, width, frequency, batches)
        batch = CiBatch()
        section = {"total_risk": sum(float(np.mean(p[1])) for p in parts.values())}
        indices = [batch.part(p[0], p[1], p[2], p[3], p[4], p[5]) for p in parts.values()]
        batch.group(section, indices)
        batch.run()
        few += section["unresolved_parts"] == 1
        high_misses += total > section["ci_high"]
        low_misses += total < section["ci_low"]
    assert few >= 0.9 * REPLICATES  # the rare class is unresolved: the regime tested
    sd = np.sqrt(REPLICATES * 0.075 * 0.925)
    assert high_misses <= 0.075 * REPLICATES + 3 * sd, high_misses
    assert low_misses <= 0.025 * REPLICATES + 3 * np.sqrt(REPLICATES * 0.025 * 0.975)
