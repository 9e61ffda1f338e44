"""The stop rule (ADR 0011): rounds, the verdict per section, the parameters refused."""

from __future__ import annotations

import numpy as np
import pytest

from risk.core.rounds import StopRule, next_round_releases
from risk.qra.convergence import stop_verdict
from risk.qra.exposure import ExposedSection

SECTION = ExposedSection(visitors_per_day=1400.0, name="trail")


def _batches(p_reach: float, n_batches: int, n: int = 100, width: float = 2.0, seed: int = 0):
    """Batches of ``n`` releases where each release reaches with probability ``p_reach``
    (one fragment, width ``width`` m)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_batches):
        hits = int(rng.binomial(n, p_reach))
        out.append(
            {
                "n": n,
                "counts": {"0": n - hits, "1": hits},
                "width_sum": {"0": 0.0, "1": hits * width},
            }
        )
    return out


def _verdict(batches, rule=None, frequency=0.5, n_releases=100_000):
    rule = StopRule() if rule is None else rule
    return stop_verdict(
        rule=rule,
        releases=sum(b["n"] for b in batches),
        n_releases=n_releases,
        sections=[("trail", SECTION, batches)],
        annual_frequency=frequency,
        vulnerability=1.0,
        block_diameter_m=1.2,
    )


def test_rounds_start_at_min_releases_then_double():
    rule = StopRule(min_releases=1000)
    assert next_round_releases(0, 20_000, rule) == 1000
    assert next_round_releases(1000, 20_000, rule) == 2000
    assert next_round_releases(16_000, 20_000, rule) == 20_000
    assert next_round_releases(0, 500, rule) == 500
    assert next_round_releases(0, 20_000, StopRule(enabled=False)) == 20_000


def test_a_section_reached_often_converges_and_a_rare_one_does_not():
    # 8,000 releases, ~2,400 reaching: two rounds in a row (4,000 and 8,000) within +-10 %
    # with no batch above 5 % of the risk (at 2,000 releases each of the 20 batches is ~5 %)
    often = _verdict(_batches(0.3, 80))
    assert often.stop and "converged" in often.reason
    (section,) = often.sections
    assert section.converged and section.relative_half_width < 0.1
    rare = _verdict(_batches(0.002, 10))  # 1,000 releases, ~2 reaching
    assert not rare.stop and "trail" in rare.reason
    assert rare.sections[0].relative_half_width > 0.1


def test_more_releases_tighten_the_interval():
    small = _verdict(_batches(0.01, 10, seed=3)).sections[0]
    large = _verdict(_batches(0.01, 160, seed=3)).sections[0]
    assert large.relative_half_width < small.relative_half_width / 2


def test_a_negligible_risk_stops_on_the_absolute_floor():
    # rare, but the class is so infrequent that its risk cannot matter
    verdict = _verdict(_batches(0.002, 10), frequency=1e-9)
    assert verdict.stop


def test_never_reached_stops_only_when_the_rule_of_three_bound_is_negligible():
    never = [{"n": 100, "counts": {"0": 100}, "width_sum": {"0": 0.0}}] * 10
    frequent = _verdict(never, frequency=16.0)  # 16 events/yr: 3/1000 could still kill
    assert not frequent.stop and "never reached" in frequent.sections[0].why
    rare = _verdict(never, frequency=1e-6)
    assert rare.stop and rare.sections[0].high < 1e-7
    unknown = _verdict(never, frequency=None)  # no magnitude-frequency row: no floor
    assert not unknown.stop


def test_no_stop_before_the_first_round_nor_without_sections_and_always_at_the_end():
    batches = _batches(0.3, 5)  # 500 releases < min_releases
    assert not _verdict(batches).stop
    no_sections = stop_verdict(
        rule=StopRule(),
        releases=4000,
        n_releases=20_000,
        sections=[],
        annual_frequency=0.5,
        vulnerability=1.0,
        block_diameter_m=1.0,
    )
    assert not no_sections.stop and "no trail section" in no_sections.reason
    end = _verdict(_batches(0.002, 10), n_releases=1000)
    assert end.stop and end.reason.startswith("all 1000 releases; 0 of 1 sections within +-10%")
    # the interval reached at the end is still reported
    assert end.sections and not end.sections[0].converged
    assert end.max_relative_half_width == end.sections[0].relative_half_width > 0.1
    off = _verdict(_batches(0.3, 40), rule=StopRule(enabled=False))
    assert not off.stop


def test_the_verdict_is_deterministic():
    batches = _batches(0.05, 20, seed=11)
    assert _verdict(batches) == _verdict(batches)


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"relative": 0}, "relative"),
        ({"absolute": -1}, "absolute"),
        ({"min_releases": 0}, "min_releases"),
        ({"min_releases": 2.5}, "min_releases"),
        ({"level": 1.5}, "level"),
        ({"resamples": 3}, "resamples"),
        ({"enabled": "yes"}, "enabled"),
        ({"min_hits": -1}, "min_hits"),
        ({"min_hits": 2.5}, "min_hits"),
        ({"min_hits": True}, "min_hits"),
        ({"tolerance": 0.1}, "unknown key"),
    ],
)
def test_bad_stop_rules_are_refused_naming_the_key(bad, message):
    with pytest.raises(ValueError, match=message):
        StopRule.from_dict(bad)


def test_the_widest_interval_reported_is_among_the_sections_the_relative_target_judges():
    # a section reached often (its interval wider than the floor) and one whose interval is
    # within the floor but wide relative to its tiny risk: the summary is the first one's width
    # 8,000 releases: the previous round (4,000) settled both too
    frequent, negligible = _batches(0.3, 80, seed=1), _batches(0.003, 80, seed=2)
    verdict = stop_verdict(
        rule=StopRule(absolute=1e-6),
        releases=8000,
        n_releases=100_000,
        sections=[("busy", SECTION, frequent), ("quiet", SECTION, negligible)],
        annual_frequency=0.005,
        vulnerability=1.0,
        block_diameter_m=1.2,
    )
    busy, quiet = verdict.sections
    assert verdict.stop and busy.converged and quiet.converged
    assert 0.5 * (quiet.high - quiet.low) <= verdict.floor < 0.5 * (busy.high - busy.low)
    assert quiet.relative_half_width > 0.1 > busy.relative_half_width
    assert verdict.max_relative_half_width == busy.relative_half_width


def test_a_few_hits_do_not_settle_a_section_by_the_relative_criterion():
    # 8 hits in 2,000 releases (5 in the first round's 1,000), a lax relative target that
    # the interval meets on both rounds: below min_hits only the exact bound may settle it,
    # and with N_i = 0.5 /yr it is far above the floor; the same batches with min_hits = 0
    # stop on the relative criterion. (A first round without any hit would not do: its
    # interval is [0, the safe-side upper end above 0], no relative precision.)
    empty = {"n": 100, "counts": {"0": 100}, "width_sum": {"0": 0.0}}
    one = {"n": 100, "counts": {"0": 99, "1": 1}, "width_sum": {"0": 0.0, "1": 2.0}}
    batches = [one if b in (0, 2, 4, 6, 8, 11, 14, 17) else empty for b in range(20)]
    lax = StopRule(relative=5.0)
    few = _verdict(batches, rule=lax)
    (section,) = few.sections
    assert not few.stop and not section.converged
    assert "fewer than min_hits = 10" in section.why
    # its upper end is at least the exact bound: N_i p_95(8, 2000) P(T/X)(W_ref) V
    from risk.qra.exposure import exposure
    from risk.qra.uncertainty import exact_upper

    bound = 0.5 * exact_upper(8, 2000) * exposure(1400.0, 2.0, 0.5, 4.5)
    assert section.high >= bound * (1 - 1e-9)
    assert _verdict(batches, rule=StopRule(relative=5.0, min_hits=0)).stop
    # a negligible class stops on the exact bound below the floor
    assert _verdict(batches, rule=lax, frequency=1e-6).stop


def test_the_relative_criterion_must_hold_on_two_rounds_in_a_row():
    # ~2,400 hits in 8,000 releases: within +-10 % at 4,000 and 8,000 releases
    batches = _batches(0.3, 80, seed=5)
    assert _verdict(batches).stop
    # the same 8,000 releases judged as a first round (no round before): not yet
    first = _verdict(batches, rule=StopRule(min_releases=8000))
    assert not first.stop and "two rounds in a row (first round)" in first.sections[0].why
    # one wider batch (5 m fronts): within +-10 % and no batch above 5 % at 8,000 releases,
    # but at 4,000 (40 batches) the wide one carried 5.3 %: the tail guard held that round,
    # so this one does not settle the section alone
    wide = [dict(b) for b in batches]
    wide[3] = {"n": 100, "counts": {"0": 70, "1": 30}, "width_sum": {"0": 0.0, "1": 150.0}}
    before = _verdict(wide[:40]).sections[0]
    assert before.relative_half_width < 0.1 and "tail guard" in before.why
    verdict = _verdict(wide)
    (section,) = verdict.sections
    assert not verdict.stop and "not at 4000 releases" in section.why
    assert section.relative_half_width < 0.1 and section.tail_share < 0.05


def test_the_tail_guard_holds_a_section_whose_risk_rests_on_one_batch():
    # 160 batches (16,000 releases) alike, within +-10 %; then one batch with a few 100 m
    # fronts carrying ~12 % of the risk: the interval may still look within the target, but
    # the round does not settle the section
    batches = _batches(0.3, 160, seed=7)
    assert _verdict(batches).stop
    wide = [dict(b) for b in batches]
    wide[100] = {"n": 100, "counts": {"0": 70, "1": 30}, "width_sum": {"0": 0.0, "1": 860.0}}
    verdict = _verdict(wide)
    (section,) = verdict.sections
    assert not verdict.stop and section.tail_share > 0.05 and "tail guard" in section.why
    # below the absolute floor the guard does not apply: the risk does not matter
    assert _verdict(wide, frequency=1e-6).stop


def test_the_batch_risks_are_the_engines_under_either_law():
    from risk.qra.convergence import _Law, _series
    from risk.qra.engine import ClassInput, class_risk

    batches = [
        {"n": 100, "counts": {"0": 90, "1": 6, "3": 4}, "width_sum": {"1": 9.0, "3": 48.0}},
        {"n": 100, "counts": {"0": 100}, "width_sum": {}},
        {"n": 50, "counts": {"0": 30, "2": 20}, "width_sum": {"0": 0.0, "2": 2400.0}},
    ]
    vulnerability = {1: 0.3, 2: 0.6, 3: 0.9}
    for cap in ("poisson", "thesis"):
        law = _Law(StopRule(), 0.7, True, vulnerability, 0.9, cap)
        risks = _series("trail", SECTION, batches, law).risks
        for batch, risk in zip(batches, risks, strict=True):
            total = sum(batch["counts"].values())
            distribution = {int(f): c / total for f, c in batch["counts"].items()}
            widths = {int(f): w / batch["counts"][f] for f, w in batch["width_sum"].items()}
            expected = class_risk(
                ClassInput("b", 0.7, distribution, widths, vulnerability, cap), SECTION
            ).risk
            assert risk == pytest.approx(expected, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("cap", ["poisson", "thesis"])
def test_the_exact_bound_takes_the_sites_law_and_the_largest_v_over_every_f(cap):
    import math

    from risk.qra.uncertainty import exact_upper

    # 14,000 persons/day: lambda(W_ref = 1.2 m) = 14000 x 1.7 / 96000 = 2.48 > 1, and a V of
    # 0.9 only from 2,000 fragments on (beyond the f = 1, 10, 100, 1000 once tried)
    busy = ExposedSection(visitors_per_day=14_000.0, name="busy")
    never = [{"n": 100, "counts": {"0": 100}, "width_sum": {}}] * 10
    verdict = stop_verdict(
        rule=StopRule(),
        releases=1000,
        n_releases=100_000,
        sections=[("busy", busy, never)],
        annual_frequency=0.01,
        vulnerability={1: 0.2, 2000: 0.9},
        block_diameter_m=1.2,
        exposure_cap=cap,
    )
    persons = 14_000.0 * (1.2 + 0.5) / 96_000.0
    fatal = -math.expm1(-0.9 * persons) if cap == "poisson" else 0.9 * min(1.0, persons)
    assert verdict.sections[0].high == pytest.approx(0.01 * exact_upper(0, 1000) * fatal)
    # a callable V: its largest value unknown here, 1 (the safe side) unless the caller says
    called = stop_verdict(
        rule=StopRule(),
        releases=1000,
        n_releases=100_000,
        sections=[("busy", busy, never)],
        annual_frequency=0.01,
        vulnerability=lambda f: 0.2,
        block_diameter_m=1.2,
        exposure_cap=cap,
    )
    assert called.sections[0].high >= verdict.sections[0].high


@pytest.mark.parametrize("settle", ["relative", "decision"])
def test_a_section_seen_a_handful_of_times_shows_zero_to_its_exact_bound(settle):
    # 3 hits in 100 batches of 20: the bootstrap-t of such a series put the upper end at
    # 5.3e3 /yr on avaGar (N_i = 16.32 /yr: no risk can exceed it); the interval shown is
    # [0, the exact bound], and the bound is below N_i
    batches = [{"n": 20, "counts": {0: 20}, "width_sum": {0: 0.0}} for _ in range(100)]
    for b in (2, 88, 90):
        batches[b] = {"n": 20, "counts": {0: 19, 1: 1}, "width_sum": {0: 0.0, 1: 0.34}}
    verdict = stop_verdict(
        rule=StopRule(min_releases=100, settle=settle),
        releases=2000,
        n_releases=4000,
        sections=[("trail", SECTION, batches)],
        annual_frequency=16.32,
        vulnerability=0.5,
        block_diameter_m=0.5,
        classes=6,
    )
    (section,) = verdict.sections
    assert section.low == 0.0
    assert 0.0 < section.risk < section.high < 16.32 * 0.5
    # the exact bound: N_i p_CP(3 of 2000) P(death | W_ref, max V), about 7.75 / 2000 of N_i
    assert section.high <= 16.32 * 8.0 / 2000
