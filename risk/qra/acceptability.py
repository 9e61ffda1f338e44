"""Where a section's individual risk lies against the acceptability lines, read off its interval.

Pure functions, no Django (ADR 0017, "The section's side of the lines"). The lines are the
site's ``stop_rule.lower_line`` and ``upper_line`` (per year; defaults 1e-6, broadly
acceptable, and 1e-4, intolerable): the same lines the decision rule stops on, read here once
for the section's *total* over the classes of one configuration, not per class.

The stop rule judges one scenario (one volume class) at a time, so it must give each class a
share ``line / K`` of each line (``risk.qra.convergence``); a section whose classes sum below a
line while one of them is above its share never settles there, however many releases run
(ADR 0017, "Measured": the smallest class's section 2 at [3.1e-7, 4.3e-7] /yr against a share
of 2.5e-7). After the analysis the QRA has every class of the configuration and the joint
interval of their sum (``risk.qra.assessment.CiBatch``: one resampling for all the classes of
the section, plus the exact bounds of the few-hit ones); that interval is read against the
lines themselves (:func:`risk.qra.convergence.decision_zone` with one class):

- ``"negligible"``: the high end below ``lower_line / 10``;
- ``"below"``: the high end below ``lower_line`` (broadly acceptable);
- ``"between"``: the low end above ``lower_line`` and the high end below ``upper_line``
  (tolerable only as low as reasonably practicable, ALARP);
- ``"above"``: the low end above ``upper_line`` (intolerable);
- ``"straddles"``: the interval contains a line: the simulation has not decided the side
  (``lines_straddled`` names it); more releases may (not if the risk lies on the line);
- ``"lower bound"``: not read (below);
- ``"unknown"``: no interval (no analysis, or the QRA asked without intervals).

Why the claim holds. For a fixed true risk, a claim read off the high end ("below",
"negligible", the high side of "between") is wrong only if the true risk is above the line
while the high end is below it: the interval's upper miss. The high end is the joint
bootstrap's (its miss at most 2.5 %, with the safe-side bound of the largest one-release
contribution, ADR 0013 point 6) plus the exact one-sided 95 % bound of each of the k classes
seen fewer than ``MIN_HITS`` times (``bounded_interval``): a union bound, so the claim holds
with at least ``1 - 0.025 - 0.05 k`` (``level``; the exact bounds are conservative in
practice: they take the widest width and the largest V). A claim read off the low end
("above", the low side of "between") is wrong only with a lower miss; the low end is that of
the *resolved* classes alone (``CiBatch``: the few-hit classes add >= 0 to the sum and are
not trusted to lift it), at most 2.5 %. The true risk lies on
one side only, so "between" is wrong with at most the larger of the two, and any wrong side
at all with at most 5 % (k = 0). A section nothing reached reads ``[0, upper bound]``: only
"below", "negligible" or "straddles".

Not covered, and so labelled: the interval holds the simulation's sampling error only (the
frequencies, vulnerabilities and exposure are taken as given); each zone is a claim per
section (k sections: up to k times the miss for "some section is on the wrong side"); after a
stop by the decision rule (``conditional_on_stopping``, ADR 0017 point 8) the estimates are
conditional on stopping and the level is not corrected for the rounds looked at. A section
with a class that a fragment budget biases low (``lower_bound``, ADR 0010) is read only from
its low end ("above"); otherwise ``"lower bound"``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from risk.core.rounds import StopRule
from risk.qra.convergence import decision_zone

__all__ = ["EXACT_BOUND_MISS", "HIGH_END_MISS", "ZONES", "ZONE_TEXT", "acceptability", "lines_of"]

#: Every zone :func:`acceptability` returns, from the safest.
ZONES = ("negligible", "below", "between", "above", "straddles", "lower bound", "unknown")

#: What each zone says to an engineer (the report, the tables, the map).
ZONE_TEXT = {
    "negligible": "negligible (below a tenth of the lower line)",
    "below": "broadly acceptable (below the lower line)",
    "between": "tolerable if ALARP (between the lines)",
    "above": "intolerable (above the upper line)",
    "straddles": "undecided (the interval contains a line)",
    "lower bound": "not read (a class's numbers are a lower bound: fragment budget)",
    "unknown": "unknown (no interval)",
}

#: The most a claim off the high end misses: the bootstrap's end, and each few-hit class's
#: exact one-sided 95 % bound (``bounded_interval``'s union bound).
HIGH_END_MISS, EXACT_BOUND_MISS = 0.025, 0.05


def lines_of(parameters: Mapping[str, Any] | None) -> StopRule:
    """The stop rule of a site's parameters, whose ``lower_line`` and ``upper_line`` (per
    year) are the acceptability lines."""
    return StopRule.from_dict((parameters or {}).get("stop_rule") or {})


def acceptability(entry: Mapping[str, Any], rule: StopRule) -> dict[str, Any]:
    """The side of the lines of an entry's individual risk (per year).

    Parameters
    ----------
    entry : mapping
        A QRA entry with ``individual_risk`` and its interval ``individual_risk_ci_low``,
        ``individual_risk_ci_high`` (per year; None without an interval),
        ``unresolved_parts`` (classes seen fewer than ``MIN_HITS`` times), ``bounded``
        (nothing reached it: the interval is ``[0, individual_risk_upper_bound]``),
        ``lower_bound`` and ``conditional_on_stopping`` (module docstring).
    rule : StopRule
        Its ``lower_line`` and ``upper_line`` (per year).

    Returns
    -------
    dict
        ``zone`` (one of :data:`ZONES`), ``text`` (:data:`ZONE_TEXT`), ``lower_line``,
        ``upper_line`` (per year), ``interval`` ([low, high] read, per year, or None),
        ``lines_straddled`` (the lines inside it, per year), ``level`` (the least
        probability that the claim is right, None without a claim), ``unresolved_parts`` and
        ``conditional_on_stopping``.
    """
    high = entry.get("individual_risk_ci_high")
    low = entry.get("individual_risk_ci_low")
    if entry.get("bounded"):
        low, high = 0.0, entry.get("individual_risk_upper_bound", high)
    unresolved = int(entry.get("unresolved_parts") or 0)
    lines = (rule.lower_line, rule.upper_line)
    if low is None or high is None:
        zone, interval, straddled = "unknown", None, []
    else:
        low, high = max(0.0, float(low)), float(high)
        zone = decision_zone(low, high, rule, classes=1) or "straddles"
        interval = [low, high]
        straddled = [line for line in lines if low <= line <= high]
        if entry.get("lower_bound") and zone != "above":
            zone = "lower bound"  # a biased-low high end supports no claim
    level = None
    if zone == "above":
        level = 1.0 - HIGH_END_MISS
    elif zone in ("negligible", "below", "between"):
        level = max(0.0, 1.0 - HIGH_END_MISS - EXACT_BOUND_MISS * unresolved)
    conditional = bool(entry.get("conditional_on_stopping"))
    text = ZONE_TEXT[zone]
    if level is not None and conditional:
        text += " (after a stop by the decision rule: not corrected for the rounds looked at)"
    return {
        "zone": zone,
        "text": text,
        "lower_line": rule.lower_line,
        "upper_line": rule.upper_line,
        "interval": interval,
        "lines_straddled": straddled,
        "level": level,
        "unresolved_parts": unresolved,
        "conditional_on_stopping": conditional,
    }
