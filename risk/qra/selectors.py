"""Selectors of the QRA: a site's risk per section, one section in every configuration, the
fences' risk reduction, and a section's stored risk history.

The QRA of a site uses its latest *done* analysis, the *active* magnitude-frequency table and
the vulnerabilities as they are now (``risk.qra.assessment``); query counts are constant.
"""

from __future__ import annotations

from typing import Any

from risk.analyses.models import Analysis
from risk.qra import engine
from risk.qra.assessment import (
    CONFIGURATIONS,
    CiBatch,
    QraInputs,
    acceptability_add,
    qra_header,
    section_entry,
    site_assessment,
)
from risk.qra.fences import fence_reduction as fence_reduction_of
from risk.qra.models import RiskSnapshot
from risk.sites.models import Site, TrailSection

__all__ = [
    "fence_reduction",
    "section_qra",
    "section_risk_history",
    "site_fn_curves",
    "site_qra",
]


def site_qra(
    *,
    site: Site,
    fragmentation: bool,
    fences: bool,
    with_ci: bool = True,
    analysis: Analysis | None = None,
) -> dict:
    """The QRA of every trail section of ``site`` in one configuration (thesis table 5.4).

    ``total_risk`` is the sum of the sections' risks: the annual probability of loss of life of
    a visitor who walks every section (per year), with its 95 % interval ``ci_low`` /
    ``ci_high``. ``analysis``: a done analysis of the site (default: the latest done one).
    Query count: constant (7).
    """
    return site_assessment(
        site=site,
        fragmentation=fragmentation,
        fences=fences,
        with_ci=with_ci,
        analysis=analysis,
    )


def _fn_points(rows, section, fn_max_fatalities: int | None) -> list[dict[str, float]]:
    n, frequency = engine.fn_curve([ci for _, ci, _ in rows], section, fn_max_fatalities)
    return [
        {"fatalities": int(k), "annual_frequency": float(f)}
        for k, f in zip(n, frequency, strict=True)
    ]


def section_qra(
    *,
    section: TrailSection,
    fn_max_fatalities: int | None = None,
    fragmentation: bool | None = None,
    fences: bool | None = None,
) -> dict:
    """The QRA of one section in the four configurations, with the risk reduction the fences
    buy (per fragmentation setting) and the F-N curve of each configuration.

    ``fragmentation`` / ``fences`` (None = both) keep only the matching configurations and,
    for ``fragmentation``, only that setting's fence reduction."""
    site = section.site
    inputs = QraInputs(site, sections=[section])
    inputs.load_reaches(CONFIGURATIONS)
    configurations = []
    totals: dict[tuple[bool, bool], float] = {}
    batch = CiBatch()
    fragmentation_filter, fences_filter = fragmentation, fences
    for fragmentation, fences in CONFIGURATIONS:
        wanted = (fragmentation_filter is None or fragmentation == fragmentation_filter) and (
            fences_filter is None or fences == fences_filter
        )
        # every configuration counts for the fence reduction; only the wanted ones get CIs
        entry = section_entry(inputs, section, fragmentation, fences, batch if wanted else None)
        totals[(fragmentation, fences)] = entry["total_risk"]
        if not wanted:
            continue
        rows = inputs.class_inputs(section, fragmentation, fences)
        configurations.append(
            (
                {"configuration": {"fragmentation": fragmentation, "fences": fences}},
                entry,
                {"fn_curve": _fn_points(rows, section, fn_max_fatalities)},
            )
        )
    batch.run()
    acceptability_add([entry for _, entry, _ in configurations], site)
    # merged after the run: the run fills the section entries' intervals in place
    configurations = [{**head, **entry, **tail} for head, entry, tail in configurations]
    reductions = {}
    for fragmentation in (False, True):
        if fragmentation_filter is not None and fragmentation != fragmentation_filter:
            continue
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


def site_fn_curves(
    *,
    site: Site,
    analysis: Analysis | None = None,
    sections: list[TrailSection] | None = None,
    fn_max_fatalities: int | None = None,
) -> dict:
    """The F-N curve of every section (or of ``sections``) in the four configurations: the
    annual frequency F (events/yr) of events with N or more fatalities on the section.

    ``{**header, "curves": [{"section_id", "name", "configuration", "expected_fatalities",
    "fn_curve": [{"fatalities", "annual_frequency"}]}]}``; constant query count (6)."""
    inputs = QraInputs(site, sections=sections, analysis=analysis)
    inputs.load_reaches(CONFIGURATIONS)
    curves = []
    for section in inputs.sections:
        for fragmentation, fences in CONFIGURATIONS:
            rows = inputs.class_inputs(section, fragmentation, fences)
            curves.append(
                {
                    "section_id": section.pk,
                    "name": section.name,
                    "configuration": {"fragmentation": fragmentation, "fences": fences},
                    "expected_fatalities": engine.expected_fatalities(
                        [ci for _, ci, _ in rows], section
                    ),
                    "fn_curve": _fn_points(rows, section, fn_max_fatalities),
                }
            )
    return {**qra_header(inputs), "unit": "events/yr with N or more fatalities", "curves": curves}


def fence_reduction(*, site: Site, fragmentation: bool, analysis: Analysis | None = None) -> dict:
    """Risk reduction bought by all fences together, per section and in total (per year)."""
    inputs = QraInputs(site, analysis=analysis)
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
