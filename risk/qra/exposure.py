"""The fragment-aware QRA arithmetic (thesis Eq. 2.2, 4.22, 4.23; table 5.4): exposure.

The QRA arithmetic lives in pure modules, no Django, no database (an import-linter contract):
``exposure`` (P_f(T/X) of a trail section), ``engine`` (the risk of a volume class and of a
section; expected fatalities and the F-N curve), ``uncertainty`` (bootstrap intervals over
chunks), ``fences`` (the risk reduction the fences buy); the reach P_f(X/D) and W_f come from
``risk.analyses.reach``. For one trail section ``j`` and one configuration
(fragmentation on/off, fences on/off)::

    R_j = sum_i sum_{f >= 1} N_i * P_f(X/D)_i * P_f(T/X)_j * V_if

    P_f(T/X)_j = min(1, f_p * (W_f + l_p) / (24 * 1000 * v_p))         (Eq. 4.23)

with ``N_i`` the annual frequency of volume class ``i`` (events/yr), ``P_f(X/D)`` the
probability that exactly ``f`` fragments of one release reach the section, ``W_f`` the mean
affected width of those releases (m, see ``docs/adr/0004-affected-width.md``), ``f_p`` the
visitor flow (persons/day), ``l_p`` the width of a person (m), ``v_p`` the walking speed (km/h)
and ``V_if`` the vulnerability (0..1). The unfragmented case is the same formula with one block
(``f`` in {0, 1}).

Units: frequencies and risks per year; widths in m; speeds in km/h; flows in persons/day.

Reading of Eq. 4.23: ``f_p / (24 * 1000 * v_p)`` is the linear density of walkers on the trail
(persons per m: flow divided by speed), so ``f_p (W + l_p) / (24 000 v_p)`` is the expected
number of persons inside the strip of width ``W + l_p`` that a rockfall of front width ``W``
hits. Capped at 1 it is used as the probability that "the element" is there; the thesis's
"individual risk" is therefore, below the cap, numerically the expected annual number of
fatalities on the section (``risk.qra.engine.expected_fatalities`` drops the cap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

__all__ = [
    "HOURS_PER_DAY",
    "METRES_PER_KM",
    "ExposedSection",
    "SectionLike",
    "check_section",
    "exposure",
    "persons_in_strip",
]

HOURS_PER_DAY = 24.0
METRES_PER_KM = 1000.0


class SectionLike(Protocol):
    """What the risk engine reads from a trail section (``risk.models.TrailSection`` fits)."""

    visitors_per_day: float
    person_width_m: float
    walking_speed_kmh: float


@dataclass(frozen=True)
class ExposedSection:
    """The exposure parameters of one trail section.

    Parameters
    ----------
    visitors_per_day : float
        f_p, visitor flow, persons/day, >= 0.
    person_width_m : float
        l_p, width of a person, m, > 0.
    walking_speed_kmh : float
        v_p, mean walking speed, km/h, > 0.
    name : str
        For reports only.
    """

    visitors_per_day: float
    person_width_m: float = 0.5
    walking_speed_kmh: float = 4.0
    name: str = ""

    def __post_init__(self) -> None:
        check_section(self)


def check_section(section: SectionLike) -> None:
    _check_flow_width_speed(
        float(section.visitors_per_day),
        0.0,
        float(section.person_width_m),
        float(section.walking_speed_kmh),
    )


def _check_flow_width_speed(
    visitors_per_day: float,
    affected_width_m: float,
    person_width_m: float,
    walking_speed_kmh: float,
) -> None:
    if not math.isfinite(visitors_per_day) or visitors_per_day < 0:
        raise ValueError(
            f"visitor flow f_p must be a finite number >= 0 persons/day, got {visitors_per_day!r}"
        )
    if not math.isfinite(affected_width_m) or affected_width_m < 0:
        raise ValueError(
            f"affected width W must be a finite number >= 0 m, got {affected_width_m!r}"
        )
    if not math.isfinite(person_width_m) or person_width_m <= 0:
        raise ValueError(f"person width l_p must be > 0 m, got {person_width_m!r}")
    if not math.isfinite(walking_speed_kmh) or walking_speed_kmh <= 0:
        raise ValueError(f"walking speed v_p must be > 0 km/h, got {walking_speed_kmh!r}")


def persons_in_strip(
    visitors_per_day: float,
    affected_width_m: float,
    person_width_m: float,
    walking_speed_kmh: float,
) -> float:
    """Expected number of walkers inside the strip a rockfall hits: Eq. 4.23 without the cap.

    Parameters
    ----------
    visitors_per_day : float
        f_p, persons/day, >= 0.
    affected_width_m : float
        W_f, width of the rockfall front on the trail, m, >= 0.
    person_width_m : float
        l_p, width of a person, m, > 0.
    walking_speed_kmh : float
        v_p, mean walking speed, km/h, > 0.

    Returns
    -------
    float
        ``f_p (W_f + l_p) / (24 * 1000 * v_p)``, persons (dimensionless), >= 0.

    Raises
    ------
    ValueError
        On a negative flow or width, or a non-positive person width or speed.
    """
    # float(): model fields may hand over Decimal or int values
    flow, width, person, speed = (
        float(value)
        for value in (visitors_per_day, affected_width_m, person_width_m, walking_speed_kmh)
    )
    _check_flow_width_speed(flow, width, person, speed)
    metres_walked_per_day = HOURS_PER_DAY * METRES_PER_KM * speed
    return flow * (width + person) / metres_walked_per_day


def exposure(
    visitors_per_day: float,
    affected_width_m: float,
    person_width_m: float,
    walking_speed_kmh: float,
) -> float:
    """P_f(T/X), the probability that a walker is in the path of the rockfall (Eq. 4.23).

    Parameters
    ----------
    visitors_per_day : float
        f_p, persons/day, >= 0.
    affected_width_m : float
        W_f, width of the rockfall front on the trail, m, >= 0.
    person_width_m : float
        l_p, width of a person, m, > 0.
    walking_speed_kmh : float
        v_p, mean walking speed, km/h, > 0.

    Returns
    -------
    float
        ``min(1, f_p (W_f + l_p) / (24 * 1000 * v_p))``, between 0 and 1.

    Raises
    ------
    ValueError
        On a negative flow or width, or a non-positive person width or speed.

    Examples
    --------
    >>> round(exposure(1400, 0.2, 0.5, 4.0), 4)
    0.0102
    """
    return min(
        1.0, persons_in_strip(visitors_per_day, affected_width_m, person_width_m, walking_speed_kmh)
    )
