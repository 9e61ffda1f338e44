"""The risk history: storing a site's current QRA with the versions of its inputs.

Written when an analysis finishes (``risk.pipeline.chunks``) and when a scheduled re-run
recomputes the risk after a magnitude-frequency or vulnerability change
(``risk.pipeline.reruns``); read by ``risk.qra.selectors.section_risk_history``.
"""

from __future__ import annotations

from risk.qra.assessment import CONFIGURATIONS, site_assessment
from risk.qra.models import RiskSnapshot
from risk.sites.models import Site

__all__ = ["risk_snapshots_write"]


_BREAKDOWN_KEYS = (
    "volume_class",
    "label",
    "annual_frequency",
    "vulnerability",
    "reach_probability",
    "exposure",
    "risk",
    "ci_low",
    "ci_high",
    "n_releases",
)


def risk_snapshots_write(*, site: Site, reason: str = "") -> int:
    """Store the site's current QRA, per section and configuration, with its versions.

    Skips a (section, configuration) whose latest snapshot came from the same analysis, MF
    table and vulnerability version with the same total (so calling it twice writes once).
    Returns the number of snapshots written; 0 without a done analysis.
    """
    latest = {
        (s.section_id, s.fragmentation, s.fences): s
        for s in RiskSnapshot.objects.filter(site=site)
        .order_by("section_id", "fragmentation", "fences", "-created", "-id")
        .distinct("section_id", "fragmentation", "fences")
    }
    rows = []
    for fragmentation, fences in CONFIGURATIONS:
        qra = site_assessment(site=site, fragmentation=fragmentation, fences=fences)
        versions = qra["versions"]
        if versions["analysis_id"] is None:
            return 0
        fingerprints = {str(s["id"]): s["input_fingerprint"] for s in versions["scenarios"]}
        mf_table = qra["mf_table"] or {}
        for section in qra["sections"]:
            key = (section["section_id"], fragmentation, fences)
            previous = latest.get(key)
            if previous is not None and (
                previous.analysis_id,
                previous.mf_table_id,
                previous.vulnerability_version,
                previous.total_risk,
            ) == (
                versions["analysis_id"],
                mf_table.get("id"),
                versions["vulnerability_version"],
                section["total_risk"],
            ):
                continue
            rows.append(
                RiskSnapshot(
                    site=site,
                    section_id=section["section_id"],
                    fragmentation=fragmentation,
                    fences=fences,
                    analysis_id=versions["analysis_id"],
                    mf_table_id=mf_table.get("id"),
                    mf_table_version=mf_table.get("version"),
                    vulnerability_version=versions["vulnerability_version"],
                    scenario_fingerprints=fingerprints,
                    total_risk=section["total_risk"],
                    ci_low=section["ci_low"],
                    ci_high=section["ci_high"],
                    breakdown=[{k: c.get(k) for k in _BREAKDOWN_KEYS} for c in section["classes"]],
                    reason=reason[:200],
                )
            )
    RiskSnapshot.objects.bulk_create(rows)
    return len(rows)
