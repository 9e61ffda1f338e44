"""Selectors of the QRA: a site's risk per section, one section in every configuration, the
fences' risk reduction, and a section's stored risk history.

The QRA of a site uses its latest *done* analysis, the *active* magnitude-frequency table and
the vulnerabilities as they are now (``risk.qra.assessment``); query counts are constant.
"""

from __future__ import annotations

from typing import Any

from risk.qra import engine
from risk.qra.assessment import (
    CONFIGURATIONS,
    CiBatch,
    QraInputs,
    qra_header,
    section_entry,
    site_assessment,
)
from risk.qra.fences import fence_reduction as fence_reduction_of
from risk.qra.models import RiskSnapshot
from risk.sites.models import Site, TrailSection

__all__ = ["fence_reduction", "section_qra", "section_risk_history", "site_qra"]


def site_qra(*, site: Site, fragmentation: bool, fences: bool, with_ci: bool = True) -> dict:
    """The QRA of every trail section of ``site`` in one configuration (thesis table 5.4).

    ``total_risk`` is the sum of the sections' risks: the annual probability of loss of life of
    a visitor who walks every section (per year). Query count: constant (7).
    """
    return site_assessment(site=site, fragmentation=fragmentation, fences=fences, with_ci=with_ci)


def section_qra(*, section: TrailSection, fn_max_fatalities: int | None = None) -> dict:
    """The QRA of one section in all four configurations, with the risk reduction the fences
    buy (per fragmentation setting) and the F-N curve of each configuration."""
    site = section.site
    inputs = QraInputs(site, sections=[section])
    inputs.load_reaches(CONFIGURATIONS)
    configurations = []
    totals: dict[tuple[bool, bool], float] = {}
    batch = CiBatch()
    for fragmentation, fences in CONFIGURATIONS:
        entry = section_entry(inputs, section, fragmentation, fences, batch)
        rows = inputs.class_inputs(section, fragmentation, fences)
        n, frequency = engine.fn_curve([ci for _, ci, _ in rows], section, fn_max_fatalities)
        totals[(fragmentation, fences)] = entry["total_risk"]
        configurations.append(
            {
                "configuration": {"fragmentation": fragmentation, "fences": fences},
                **entry,
                "fn_curve": [
                    {"fatalities": int(k), "annual_frequency": float(f)}
                    for k, f in zip(n, frequency, strict=True)
                ],
            }
        )
    batch.run()
    reductions = {}
    for fragmentation in (False, True):
        reduction = fence_reduction_of(
            {section.pk: totals[(fragmentation, False)]},
            {section.pk: totals[(fragmentation, True)]},
        ).total
        reductions["fragmental" if fragmentation else "unfragmented"] = {
            "absolute": reduction.absolute,
            "relative": reduction.relative,
        }
    return {
        **qra_header(inputs),
        "section_id": section.pk,
        "name": section.name,
        "configurations": configurations,
        "fence_reduction": reductions,
    }


def fence_reduction(*, site: Site, fragmentation: bool) -> dict:
    """Risk reduction bought by all fences together, per section and in total (per year)."""
    inputs = QraInputs(site)
    inputs.load_reaches([(fragmentation, False), (fragmentation, True)])
    without = {
        s.pk: section_entry(inputs, s, fragmentation, False)["total_risk"] for s in inputs.sections
    }
    with_ = {
        s.pk: section_entry(inputs, s, fragmentation, True)["total_risk"] for s in inputs.sections
    }
    result = fence_reduction_of(without, with_)
    return {
        "sections": {k: r._asdict() for k, r in result.sections.items()},
        "total": result.total._asdict(),
    }


def section_risk_history(
    *, section: TrailSection, fragmentation: bool | None = None, fences: bool | None = None
) -> list[dict[str, Any]]:
    """A section's stored risk over time, oldest first, each with the versions it came from
    (analysis, MF table version, vulnerability fingerprint, scenario fingerprints). One query."""
    queryset = RiskSnapshot.objects.filter(section=section)
    if fragmentation is not None:
        queryset = queryset.filter(fragmentation=fragmentation)
    if fences is not None:
        queryset = queryset.filter(fences=fences)
    return [
        {
            "id": s.pk,
            "created": s.created,
            "configuration": {"fragmentation": s.fragmentation, "fences": s.fences},
            "analysis_id": s.analysis_id,
            "mf_table": {"id": s.mf_table_id, "version": s.mf_table_version},
            "vulnerability_version": s.vulnerability_version,
            "scenario_fingerprints": s.scenario_fingerprints,
            "total_risk": s.total_risk,
            "ci_low": s.ci_low,
            "ci_high": s.ci_high,
            "classes": s.breakdown,
            "reason": s.reason,
        }
        for s in queryset.order_by("created", "id")
    ]
