"""The side of the acceptability lines of a section's individual risk (risk.qra.acceptability).

The pure reading here; its error rate against a known truth is in test_coverage.py
(``test_the_side_of_the_lines_is_claimed_wrongly_...``), the QRA's entries in
test_qra_selectors.py."""

from __future__ import annotations

import pytest

from risk.core.rounds import StopRule
from risk.qra.acceptability import ZONE_TEXT, ZONES, acceptability, lines_of

RULE = StopRule()  # lines 1e-6 and 1e-4 /yr


def _entry(low, high, estimate=None, bounded=False, bound=None):
    return {
        "individual_risk": estimate if estimate is not None else low,
        "individual_risk_ci_low": low,
        "individual_risk_ci_high": high,
        "individual_risk_upper_bound": bound if bound is not None else high,
        "bounded": bounded,
    }


@pytest.mark.parametrize(
    ("low", "high", "zone", "straddled"),
    [
        (1e-9, 9e-8, "negligible", []),
        (1e-8, 2e-7, "below", []),
        (0.0, 9.9e-7, "below", []),
        (5e-7, 2e-6, "straddles", [1e-6]),
        (2e-6, 5e-5, "between", []),
        (5e-5, 2e-4, "straddles", [1e-4]),
        (5e-7, 2e-4, "straddles", [1e-6, 1e-4]),
        (1.1e-4, 1e-3, "above", []),
    ],
)
def test_each_zone_is_read_off_the_interval(low, high, zone, straddled):
    out = acceptability(_entry(low, high), RULE)
    assert out["zone"] == zone
    assert out["text"] == ZONE_TEXT[zone]
    assert out["interval"] == [low, high]
    assert out["lines_straddled"] == straddled
    assert (out["lower_line"], out["upper_line"]) == (1e-6, 1e-4)


def test_the_estimate_does_not_decide_the_interval_does():
    # an estimate below the lower line with a high end above it: undecided, not "below"
    assert acceptability(_entry(3e-7, 1.5e-6, estimate=8e-7), RULE)["zone"] == "straddles"
    # an estimate above it with the low end below: undecided, not "between"
    assert acceptability(_entry(8e-7, 3e-6, estimate=1.2e-6), RULE)["zone"] == "straddles"


def test_a_section_nothing_reached_reads_zero_to_its_bound():
    # bounded: the interval is [0, upper bound], whatever ci_low says
    out = acceptability(_entry(None, None, bounded=True, bound=4e-7), RULE)
    assert out["zone"] == "below" and out["interval"] == [0.0, 4e-7]
    out = acceptability(_entry(None, None, bounded=True, bound=3e-6), RULE)
    assert out["zone"] == "straddles" and out["lines_straddled"] == [1e-6]


def test_no_interval_is_unknown_never_a_side():
    out = acceptability({"individual_risk": 5e-5}, RULE)
    assert out["zone"] == "unknown" and out["interval"] is None


def test_a_bootstrap_low_end_below_zero_reads_as_zero():
    out = acceptability(_entry(-1e-7, 5e-7), RULE)
    assert out["interval"] == [0.0, 5e-7] and out["zone"] == "below"


def test_the_site_s_own_lines_are_read():
    rule = lines_of({"stop_rule": {"lower_line": 1e-5, "upper_line": 1e-3}})
    assert acceptability(_entry(2e-6, 8e-6), rule)["zone"] == "below"
    assert acceptability(_entry(2e-6, 8e-6), lines_of({}))["zone"] == "between"
    assert lines_of(None) == StopRule()


@pytest.mark.parametrize(
    "stop_rule",
    [
        {"lower_line": 1e-4, "upper_line": 1e-6},
        {"lower_line": -1.0},
        {"lower_line": "1e-6"},
        {"lines": [1e-6, 1e-4]},
    ],
)
def test_bad_lines_are_refused_with_a_clear_error(stop_rule):
    with pytest.raises(ValueError, match="stop_rule"):
        lines_of({"stop_rule": stop_rule})


def test_every_zone_has_its_text():
    assert set(ZONE_TEXT) == set(ZONES)


@pytest.mark.parametrize(
    ("low", "high", "zone"),
    [
        (0.0, 1e-7, "below"),  # high = lower / 10: not strictly below a tenth
        (0.0, 1e-6, "straddles"),  # high on the lower line
        (1e-4, 2e-4, "straddles"),  # low on the upper line
        (1e-6, 5e-6, "straddles"),  # low on the lower line
    ],
)
def test_an_end_on_a_line_decides_nothing(low, high, zone):
    assert acceptability(_entry(low, high), RULE)["zone"] == zone


def test_a_bound_below_a_tenth_of_the_lower_line_is_negligible():
    out = acceptability(_entry(None, None, bounded=True, bound=5e-8), RULE)
    assert out["zone"] == "negligible" and out["level"] == pytest.approx(0.975)


def test_a_missing_end_is_unknown():
    assert acceptability(_entry(None, 5e-7), RULE)["zone"] == "unknown"
    assert acceptability(_entry(1e-7, None), RULE)["zone"] == "unknown"


@pytest.mark.parametrize(("unresolved", "level"), [(0, 0.975), (1, 0.925), (3, 0.825)])
def test_the_level_of_a_high_end_claim_pays_for_each_few_hit_class(unresolved, level):
    entry = {**_entry(1e-8, 5e-7), "unresolved_parts": unresolved}
    out = acceptability(entry, RULE)
    assert out["zone"] == "below" and out["level"] == pytest.approx(level)
    assert out["unresolved_parts"] == unresolved
    # a low-end claim does not: the resolved classes' low end alone
    above = {**_entry(2e-4, 5e-4), "unresolved_parts": unresolved}
    assert acceptability(above, RULE)["level"] == pytest.approx(0.975)
    # no claim, no level
    assert acceptability({**_entry(5e-7, 2e-6), "unresolved_parts": unresolved}, RULE)[
        "level"
    ] is None


def test_a_lower_bound_is_read_only_from_its_low_end():
    entry = {**_entry(1e-8, 5e-7), "lower_bound": True}
    out = acceptability(entry, RULE)
    assert out["zone"] == "lower bound" and out["level"] is None
    assert "lower bound" in out["text"]
    assert acceptability({**_entry(2e-4, 5e-4), "lower_bound": True}, RULE)["zone"] == "above"


def test_a_reading_after_a_decision_stop_says_so():
    out = acceptability({**_entry(1e-8, 5e-7), "conditional_on_stopping": True}, RULE)
    assert out["zone"] == "below" and out["conditional_on_stopping"] is True
    assert "after a stop by the decision rule" in out["text"]
    plain = acceptability(_entry(1e-8, 5e-7), RULE)
    assert plain["conditional_on_stopping"] is False and plain["text"] == ZONE_TEXT["below"]
