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
  (``lines_straddled`` names it); more releases, or a wider stop rule, can.
- ``"unknown"``: no interval (a single batch, or no analysis).

Why the claim holds (at the interval's level, 95 %): a claim read off the high end ("below",
"negligible", the high side of "between") is wrong only if the true risk is above the line
while the high end is below it, the interval's upper miss (at most 2.5 % for the bootstrap's
end; its upper end is at least the safe-side bound of the largest one-release contribution,
ADR 0013 point 6, and with a few-hit class the exact bound's union, ``bounded_interval``); a
claim read off the low end ("above", the low side of "between") is wrong only with the
interval's lower miss (2.5 %). So "between" is right with at least 95 %, the others with at
least 97.5 %. A section nothing reached reads ``[0, upper bound]``: only "below" or
"negligible" (or "straddles"). Not covered: after a stop by the decision rule the estimates
are conditional on stopping (ADR 0017 point 8; the zone that stopped them is what it
guarantees, per class).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from risk.core.rounds import StopRule
from risk.qra.convergence import decision_zone

__all__ = ["ZONES", "ZONE_TEXT", "acceptability", "lines_of"]

#: Every zone :func:`acceptability` returns, from the safest.
ZONES = ("negligible", "below", "between", "above", "straddles", "unknown")

#: What each zone says to an engineer (the report, the tables, the map).
ZONE_TEXT = {
    "negligible": "negligible (below a tenth of the lower line)",
    "below": "broadly acceptable (below the lower line)",
    "between": "tolerable if ALARP (between the lines)",
    "above": "intolerable (above the upper line)",
    "straddles": "undecided (the interval contains a line)",
    "unknown": "unknown (no interval)",
}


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
        ``individual_risk_ci_high`` (per year; None without an interval) and ``bounded``
        (nothing reached it: the interval is ``[0, individual_risk_upper_bound]``).
    rule : StopRule
        Its ``lower_line`` and ``upper_line`` (per year).

    Returns
    -------
    dict
        ``zone`` (one of :data:`ZONES`), ``text`` (:data:`ZONE_TEXT`), ``lower_line``,
        ``upper_line`` (per year), ``interval`` ([low, high] read, per year, or None) and
        ``lines_straddled`` (the lines inside the interval, per year).
    """
    low = entry.get("individual_risk_ci_low")
    high = entry.get("individual_risk_ci_high")
    if entry.get("bounded"):
        low, high = 0.0, entry.get("individual_risk_upper_bound", high)
    lines = (rule.lower_line, rule.upper_line)
    if low is None or high is None:
        zone, interval, straddled = "unknown", None, []
    else:
        low, high = max(0.0, float(low)), float(high)
        zone = decision_zone(low, high, rule, classes=1) or "straddles"
        interval = [low, high]
        straddled = [line for line in lines if low <= line <= high]
    return {
        "zone": zone,
        "text": ZONE_TEXT[zone],
        "lower_line": rule.lower_line,
        "upper_line": rule.upper_line,
        "interval": interval,
        "lines_straddled": straddled,
    }
