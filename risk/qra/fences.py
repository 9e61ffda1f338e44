"""The risk reduction that fences buy, per section, in total and per fence.

Pure functions, no Django; risks are annual probabilities of loss of life (per year).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from risk.qra.engine import SectionRisk

__all__ = ["FenceReduction", "Reduction", "fence_reduction"]


class Reduction(NamedTuple):
    """Risk reduction: ``absolute`` = without - with (per year); ``relative`` = absolute /
    without (None when the risk without is 0). Negative values mean the fences add risk."""

    absolute: float
    relative: float | None


@dataclass(frozen=True)
class FenceReduction:
    """Risk reduction bought by fences.

    Attributes
    ----------
    sections : dict
        ``{section: Reduction}``.
    total : Reduction
        On the sum of the section risks (a walker who walks every section).
    per_fence : dict
        ``{fence: FenceReduction}`` of each fence alone, when per-fence results were given.
    """

    sections: dict[Any, Reduction]
    total: Reduction
    per_fence: dict[Any, FenceReduction] = field(default_factory=dict)


def _risk_value(value: float | SectionRisk) -> float:
    risk = float(value.total) if isinstance(value, SectionRisk) else float(value)
    if not (math.isfinite(risk) and risk >= 0):
        raise ValueError(f"a risk must be a finite number >= 0 per year, got {risk!r}")
    return risk


def _reduction(without: float, with_: float) -> Reduction:
    absolute = without - with_
    return Reduction(absolute, absolute / without if without > 0 else None)


def _section_reductions(
    risk_without: Mapping[Any, float | SectionRisk], risk_with: Mapping[Any, float | SectionRisk]
) -> FenceReduction:
    if set(risk_without) != set(risk_with):
        missing = set(risk_without) ^ set(risk_with)
        raise ValueError(
            f"sections differ between the two configurations: {sorted(map(str, missing))}"
        )
    sections = {
        key: _reduction(_risk_value(risk_without[key]), _risk_value(risk_with[key]))
        for key in risk_without
    }
    total = _reduction(
        math.fsum(_risk_value(v) for v in risk_without.values()),
        math.fsum(_risk_value(v) for v in risk_with.values()),
    )
    return FenceReduction(sections=sections, total=total)


def fence_reduction(
    risk_without: Mapping[Any, float | SectionRisk],
    risk_with: Mapping[Any, float | SectionRisk],
    per_fence: Mapping[Any, Mapping[Any, float | SectionRisk]] | None = None,
) -> FenceReduction:
    """The risk reduction that the fences buy, per section and in total (and per fence).

    Parameters
    ----------
    risk_without : mapping of section to float or SectionRisk
        Annual risk of each section with no fence (per year).
    risk_with : mapping of section to float or SectionRisk
        The same sections with all fences in place.
    per_fence : mapping of fence to (mapping of section to float or SectionRisk), optional
        For each fence, the section risks with only that fence in place.

    Returns
    -------
    FenceReduction
        ``sections`` and ``total`` compare ``risk_without`` with ``risk_with``; each entry of
        ``per_fence`` compares ``risk_without`` with that fence alone.

    Notes
    -----
    The per-fence reductions need not add up to the total: fences in series catch the same
    blocks, and a fence can deflect blocks onto another section.
    """
    result = _section_reductions(risk_without, risk_with)
    fences = {
        fence: _section_reductions(risk_without, alone)
        for fence, alone in (per_fence or {}).items()
    }
    return FenceReduction(sections=result.sections, total=result.total, per_fence=fences)
