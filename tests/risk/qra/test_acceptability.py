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
