"""Selectors: the reads of the risk domain, with a number of queries that does not grow with
the number of sites, sections or classes. The QRA arithmetic is in ``risk.qra`` (pure).

The QRA of a site uses its latest *done* analysis (its SectionReach rows), the *active*
magnitude-frequency table and the vulnerabilities as they are now: N_i and V may be revised
without re-simulating.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from typing import Any

import numpy as np
from django.db.models import Count, OuterRef, Q, QuerySet, Subquery

from . import qra
from .models import (
    Analysis,
    Chunk,
    Deposit,
    MagnitudeFrequencyRow,
    MagnitudeFrequencyTable,
    Scenario,
    SectionReach,
    Site,
    Status,
    TrailSection,
    VolumeClass,
    Vulnerability,
)

#: V used for a volume class without any vulnerability row: conservative (every hit fatal).
DEFAULT_VULNERABILITY = 1.0
#: Bootstrap resamples of the confidence intervals (fixed seed: reproducible intervals).
CI_RESAMPLES = 1000
CI_LEVEL = 0.95
CONFIGURATIONS = [(False, False), (True, False), (False, True), (True, True)]


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


def analyses_with_progress(queryset: QuerySet[Analysis] | None = None) -> QuerySet[Analysis]:
    """Analyses annotated with ``chunks_total`` and ``chunks_done`` (one query)."""
    queryset = Analysis.objects.all() if queryset is None else queryset
    return queryset.annotate(
        chunks_total=Count("scenarios__chunks"),
        chunks_done=Count("scenarios__chunks", filter=Q(scenarios__chunks__status=Status.DONE)),
    )


def progress_of(obj) -> dict[str, Any]:
    """{chunks_done, chunks_total, fraction (0..1)} of an annotated analysis or a scenario."""
    total = getattr(obj, "chunks_total", 0) or 0
    done = getattr(obj, "chunks_done", 0) or 0
    return {"chunks_done": done, "chunks_total": total, "fraction": done / total if total else 0.0}


def site_list() -> list[Site]:
    """All sites, each with ``last_analysis`` (annotated with progress, or None): 2 queries."""
    latest = Analysis.objects.filter(site=OuterRef("pk")).order_by("-created", "-id")
    sites = list(Site.objects.annotate(last_analysis_id=Subquery(latest.values("id")[:1])))
    ids = [s.last_analysis_id for s in sites if s.last_analysis_id]
    analyses = (
        {a.pk: a for a in analyses_with_progress(Analysis.objects.filter(pk__in=ids))}
        if ids
        else {}
    )
    for site in sites:
        site.last_analysis = analyses.get(site.last_analysis_id)
    return sites


def site_detail(*, site: Site) -> Site:
    latest = analyses_with_progress(site.analyses.order_by("-created", "-id")).first()
    site.last_analysis = latest
    return site


def scenarios_of(*, site: Site, analysis: Analysis | None = None) -> QuerySet[Scenario]:
    """The scenarios of ``analysis`` (default: the site's latest), with their volume class."""
    analysis = analysis or site.analyses.order_by("-created", "-id").first()
    if analysis is None:
        return Scenario.objects.none()
    return (
        Scenario.objects.filter(analysis=analysis)
        .select_related("volume_class")
        .order_by("volume_class__order", "fragmentation", "fences")
    )


def latest_done_analysis(*, site: Site) -> Analysis | None:
    return site.analyses.filter(status=Status.DONE).order_by("-finished", "-id").first()


# --------------------------------------------------------------------------------------------
# QRA
# --------------------------------------------------------------------------------------------


def _vulnerability_function(rows: list[Vulnerability]):
    """V(f) of one class: the row whose range [fragments_min, fragments_max] holds f; else the
    row with the largest fragments_min <= f; else the smallest range; no row: 1 (conservative)."""
    rows = sorted(rows, key=lambda r: r.fragments_min)
    if not rows:
        return DEFAULT_VULNERABILITY

    def v(fragments: int) -> float:
        below = None
        for row in rows:
            if row.fragments_min <= fragments and (
                row.fragments_max is None or fragments <= row.fragments_max
            ):
                return row.value
            if row.fragments_min <= fragments:
                below = row
        return (below or rows[0]).value

    return v


def _distribution(counts: dict, width_sum: dict) -> tuple[dict[int, float], dict[int, float], int]:
    """{f: P_f} and {f: W_f (m)} from per-release counts and width sums."""
    counts_int = {int(f): int(c) for f, c in counts.items()}
    n = sum(counts_int.values())
    if n == 0:
        return {}, {}, 0
    widths = {int(f): float(w) for f, w in width_sum.items()}
    distribution = {f: c / n for f, c in counts_int.items()}
    mean_width = {f: widths.get(f, 0.0) / c for f, c in counts_int.items() if c > 0}
    return distribution, mean_width, n


class _QraInputs:
    """Everything the QRA of a site needs, read in a fixed number of queries."""

    def __init__(self, site: Site, sections: list[TrailSection] | None = None):
        self.site = site
        self.analysis = latest_done_analysis(site=site)
        self.sections = (
            sections if sections is not None else list(site.trail_sections.order_by("name", "id"))
        )
        self.classes: list[VolumeClass] = list(site.volume_classes.order_by("order"))
        self.table = MagnitudeFrequencyTable.objects.filter(site=site, is_active=True).first()
        self.frequency: dict[int, float] = {}
        if self.table is not None:
            self.frequency = {
                row.volume_class_id: row.annual_frequency
                for row in MagnitudeFrequencyRow.objects.filter(table=self.table)
            }
        vulnerability_rows: dict[int, list[Vulnerability]] = defaultdict(list)
        self.vulnerability_rows = list(Vulnerability.objects.filter(site=site))
        for row in self.vulnerability_rows:
            vulnerability_rows[row.volume_class_id].append(row)
        self.vulnerability = {
            vc.pk: _vulnerability_function(vulnerability_rows.get(vc.pk, [])) for vc in self.classes
        }
        # (section id, class id, fragmentation, fences) -> SectionReach
        self.reaches: dict[tuple[int, int, bool, bool], SectionReach] = {}

    def load_reaches(self, configurations: Iterable[tuple[bool, bool]]) -> None:
        if self.analysis is None:
            return
        configurations = list(configurations)
        condition = Q()
        for fragmentation, fences in configurations:
            condition |= Q(scenario__fragmentation=fragmentation, scenario__fences=fences)
        queryset = (
            SectionReach.objects.filter(condition, scenario__analysis=self.analysis)
            .select_related("scenario")
            .defer("scenario__parameters", "scenario__error")
        )
        if len(self.sections) < 50:
            queryset = queryset.filter(section__in=[s.pk for s in self.sections])
        for reach in queryset:
            s = reach.scenario
            self.reaches[(reach.section_id, s.volume_class_id, s.fragmentation, s.fences)] = reach

    def class_inputs(self, section, fragmentation, fences):
        """[(VolumeClass, ClassInput, SectionReach or None)] of one section and configuration."""
        rows = []
        for vc in self.classes:
            reach = self.reaches.get((section.pk, vc.pk, fragmentation, fences))
            rows.append(
                (
                    vc,
                    qra.ClassInput(
                        label=vc.label,
                        annual_frequency=self.frequency.get(vc.pk, 0.0),
                        distribution=reach.distribution if reach else {},
                        widths=reach.mean_width if reach else {},
                        vulnerability=self.vulnerability[vc.pk],
                    ),
                    reach,
                )
            )
        return rows


def chunk_class_risks(
    reach: SectionReach | None, class_input: qra.ClassInput, section
) -> tuple[np.ndarray, np.ndarray]:
    """Per chunk of ``reach`` (in chunk order): its releases and the class risk (per year)
    computed from that chunk alone, vectorised over the chunks.

    It is the arithmetic of ``qra.class_risk`` (Eq. 4.22/4.23, exposure capped at 1) applied to
    each chunk's own P_f(X/D) and W_f; ``tests/risk/test_selectors.py`` checks it against
    ``qra.class_risk`` chunk by chunk. Only the confidence intervals use it: the point
    estimate is always ``qra.section_risk`` of the pooled chunks.
    """
    entries = [e for e in (reach.chunk_reach or []) if e.get("n")] if reach is not None else []
    if not entries:
        return np.zeros(0), np.zeros(0)
    fragments = sorted({int(f) for e in entries for f in e.get("counts", {}) if int(f) >= 1})
    n = np.array([float(e["n"]) for e in entries])
    if not fragments:
        return n, np.zeros(len(entries))
    column = {f: j for j, f in enumerate(fragments)}
    counts = np.zeros((len(entries), len(fragments)))
    width_sums = np.zeros_like(counts)
    for k, entry in enumerate(entries):
        for f, c in entry.get("counts", {}).items():
            if int(f) >= 1:
                counts[k, column[int(f)]] = c
        for f, w in entry.get("width_sum", {}).items():
            if int(f) >= 1:
                width_sums[k, column[int(f)]] = w
    probability = counts / n[:, None]
    width = np.divide(width_sums, counts, out=np.zeros_like(counts), where=counts > 0)
    exposure = np.minimum(
        1.0,
        section.visitors_per_day
        * (width + section.person_width_m)
        / (qra.HOURS_PER_DAY * qra.METRES_PER_KM * section.walking_speed_kmh),
    )
    vulnerability = class_input.vulnerability
    v = np.array(
        [vulnerability(f) if callable(vulnerability) else float(vulnerability) for f in fragments]
    )
    risks = class_input.annual_frequency * (probability * exposure * v).sum(axis=1)
    return n, risks


def bootstrap_many(
    values: np.ndarray,
    weights: np.ndarray,
    n_boot: int = CI_RESAMPLES,
    seed: int = 0,
    level: float = CI_LEVEL,
) -> tuple[np.ndarray, np.ndarray]:
    """``qra.bootstrap_ci`` for many series at once: ``values`` and ``weights`` of shape
    (n_chunks, n_series) -> (low, high), each of shape (n_series,).

    The same resampling (same seed, same draws) as ``qra.bootstrap_ci`` applied to each
    column, as one matrix product instead of one call per series.
    """
    n_chunks = values.shape[0]
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, n_chunks, size=(int(n_boot), n_chunks))
    times_picked = np.zeros((int(n_boot), n_chunks))
    np.add.at(times_picked, (np.arange(int(n_boot))[:, None], picks), 1.0)
    means = (times_picked @ (weights * values)) / (times_picked @ weights)
    tail = (1.0 - level) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail], axis=0)
    return low, high


class _CiBatch:
    """Collects per-chunk risk series and fills their entries' ``ci_low``/``ci_high``."""

    def __init__(self):
        self.groups: dict[int, list[tuple[dict, np.ndarray, np.ndarray]]] = defaultdict(list)

    def add(self, entry: dict, n: np.ndarray, risks: np.ndarray) -> None:
        if len(risks) >= 2:
            self.groups[len(risks)].append((entry, n, risks))

    def run(self) -> None:
        for items in self.groups.values():
            weights = np.stack([n for _, n, _ in items], axis=1)
            values = np.stack([r for _, _, r in items], axis=1)
            low, high = bootstrap_many(values, weights)
            for (entry, _, _), lo, hi in zip(items, low, high, strict=True):
                entry["ci_low"], entry["ci_high"] = float(lo), float(hi)


def _json_keys(mapping: dict) -> dict[str, float]:
    return {str(k): v for k, v in sorted(((int(k), v) for k, v in mapping.items()))}


def _section_entry(
    inputs: _QraInputs, section, fragmentation: bool, fences: bool, batch: _CiBatch | None = None
) -> dict[str, Any]:
    """One section's breakdown; with ``batch``, its chunk series are queued for the CIs."""
    rows = inputs.class_inputs(section, fragmentation, fences)
    result = qra.section_risk([ci for _, ci, _ in rows], section)
    classes = []
    section_series: list[tuple[np.ndarray, np.ndarray]] = []
    for (vc, class_input, reach), row in zip(rows, result.classes, strict=True):
        entry = {
            "volume_class": vc.pk,
            "label": vc.label,
            "annual_frequency": inputs.frequency.get(vc.pk),
            "vulnerability": row.vulnerability,
            "reach_probability": row.reach_probability,
            "exposure": row.exposure,
            "risk": row.risk,
            "ci_low": None,
            "ci_high": None,
            "n_releases": reach.n_releases if reach else 0,
            "distribution": _json_keys(reach.distribution) if reach else {},
            "widths": _json_keys(reach.mean_width) if reach else {},
        }
        classes.append(entry)
        if batch is not None:
            n, risks = chunk_class_risks(reach, class_input, section)
            batch.add(entry, n, risks)
            if len(risks):
                section_series.append((n, risks))
    entry = {
        "section_id": section.pk,
        "name": section.name,
        "visitors_per_day": section.visitors_per_day,
        "person_width_m": section.person_width_m,
        "walking_speed_kmh": section.walking_speed_kmh,
        "total_risk": result.total,
        "ci_low": None,
        "ci_high": None,
        "expected_fatalities": qra.expected_fatalities([ci for _, ci, _ in rows], section),
        "classes": classes,
    }
    if batch is not None and section_series:
        # the classes' chunks share their release indices (same chunking, common seeds): the
        # section's risk of chunk k is the sum of its classes' risks of chunk k
        length = min(len(r) for _, r in section_series)
        n = np.max([n[:length] for n, _ in section_series], axis=0)
        batch.add(entry, n, np.sum([r[:length] for _, r in section_series], axis=0))
    return entry


def _header(inputs: _QraInputs) -> dict[str, Any]:
    analysis = inputs.analysis
    return {
        "site_id": inputs.site.pk,
        "analysis_id": analysis.pk if analysis else None,
        "analysis_finished": analysis.finished if analysis else None,
        "stale": inputs.site.stale,
        "mf_table": {"id": inputs.table.pk, "version": inputs.table.version}
        if inputs.table
        else None,
        "versions": _versions(inputs),
        "unit": "annual probability of loss of life (1/yr)",
    }


def _versions(inputs: _QraInputs) -> dict[str, Any]:
    """The versions of the inputs this QRA came from (no extra query): the analysis, the MF
    table version, the vulnerability fingerprint and the scenarios' input fingerprints."""
    from .reruns import vulnerability_version

    scenarios = {reach.scenario.pk: reach.scenario for reach in inputs.reaches.values()}
    return {
        "analysis_id": inputs.analysis.pk if inputs.analysis else None,
        "mf_table_version": inputs.table.version if inputs.table else None,
        "vulnerability_version": vulnerability_version(rows=inputs.vulnerability_rows),
        "scenarios": [
            {
                "id": s.pk,
                "volume_class": s.volume_class_id,
                "fragmentation": s.fragmentation,
                "fences": s.fences,
                "input_fingerprint": s.input_fingerprint,
                "reused_from": s.reused_from_id,
            }
            for s in sorted(
                scenarios.values(),
                key=lambda s: (s.volume_class_id, s.fragmentation, s.fences, s.pk),
            )
        ],
    }


def site_qra(*, site: Site, fragmentation: bool, fences: bool, with_ci: bool = True) -> dict:
    """The QRA of every trail section of ``site`` in one configuration (thesis table 5.4).

    ``total_risk`` is the sum of the sections' risks: the annual probability of loss of life of
    a visitor who walks every section (per year). Query count: constant (7).
    """
    inputs = _QraInputs(site)
    inputs.load_reaches([(fragmentation, fences)])
    batch = _CiBatch() if with_ci else None
    sections = [
        _section_entry(inputs, section, fragmentation, fences, batch) for section in inputs.sections
    ]
    if batch is not None:
        batch.run()
    return {
        **_header(inputs),
        "configuration": {"fragmentation": fragmentation, "fences": fences},
        "total_risk": math.fsum(s["total_risk"] for s in sections),
        "sections": sections,
    }


def section_qra(*, section: TrailSection, fn_max_fatalities: int | None = None) -> dict:
    """The QRA of one section in all four configurations, with the risk reduction the fences
    buy (per fragmentation setting) and the F-N curve of each configuration."""
    site = section.site
    inputs = _QraInputs(site, sections=[section])
    inputs.load_reaches(CONFIGURATIONS)
    configurations = []
    totals: dict[tuple[bool, bool], float] = {}
    batch = _CiBatch()
    for fragmentation, fences in CONFIGURATIONS:
        entry = _section_entry(inputs, section, fragmentation, fences, batch)
        rows = inputs.class_inputs(section, fragmentation, fences)
        n, frequency = qra.fn_curve([ci for _, ci, _ in rows], section, fn_max_fatalities)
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
        reduction = qra.fence_reduction(
            {section.pk: totals[(fragmentation, False)]},
            {section.pk: totals[(fragmentation, True)]},
        ).total
        reductions["fragmental" if fragmentation else "unfragmented"] = {
            "absolute": reduction.absolute,
            "relative": reduction.relative,
        }
    return {
        **_header(inputs),
        "section_id": section.pk,
        "name": section.name,
        "configurations": configurations,
        "fence_reduction": reductions,
    }


def fence_reduction(*, site: Site, fragmentation: bool) -> dict:
    """Risk reduction bought by all fences together, per section and in total (per year)."""
    inputs = _QraInputs(site)
    inputs.load_reaches([(fragmentation, False), (fragmentation, True)])
    without = {
        s.pk: _section_entry(inputs, s, fragmentation, False)["total_risk"] for s in inputs.sections
    }
    with_ = {
        s.pk: _section_entry(inputs, s, fragmentation, True)["total_risk"] for s in inputs.sections
    }
    result = qra.fence_reduction(without, with_)
    return {
        "sections": {k: r._asdict() for k, r in result.sections.items()},
        "total": result.total._asdict(),
    }


# --------------------------------------------------------------------------------------------
# Map layers
# --------------------------------------------------------------------------------------------


def deposits(
    *,
    site: Site,
    fragmentation: bool,
    fences: bool,
    volume_class: int | None = None,
    limit: int = 20_000,
) -> QuerySet[Deposit]:
    """Deposit points of the latest done analysis in one configuration."""
    analysis = latest_done_analysis(site=site)
    if analysis is None:
        return Deposit.objects.none()
    queryset = Deposit.objects.filter(
        scenario__analysis=analysis,
        scenario__fragmentation=fragmentation,
        scenario__fences=fences,
    )
    if volume_class is not None:
        queryset = queryset.filter(scenario__volume_class_id=volume_class)
    return queryset.select_related("scenario__volume_class").order_by("id")[:limit]


def deposits_feature_collection(
    *,
    site: Site,
    fragmentation: bool,
    fences: bool,
    volume_class: int | None = None,
    limit: int = 20_000,
) -> dict:
    """The deposits of :func:`deposits` as a GeoJSON FeatureCollection in EPSG:4326.

    PostGIS transforms and rounds the points (``ST_AsGeoJSON(ST_Transform(geom, 4326), 7)``,
    about 1 cm); no GEOS object is built per row, so tens of thousands of points take well
    under a second.
    """
    import json

    from django.contrib.gis.db.models.functions import AsGeoJSON, Transform

    rows = (
        deposits(
            site=site,
            fragmentation=fragmentation,
            fences=fences,
            volume_class=volume_class,
            limit=limit,
        )
        .annotate(geojson=AsGeoJSON(Transform("geom", 4326), precision=7))
        .values(
            "id",
            "geojson",
            "volume_m3",
            "release",
            "generation",
            "status",
            "runout_m",
            "scenario__volume_class_id",
        )
    )
    features = [
        {
            "type": "Feature",
            "geometry": json.loads(row["geojson"]),
            "properties": {
                "id": row["id"],
                "volume_m3": row["volume_m3"],
                "release": row["release"],
                "generation": row["generation"],
                "status": row["status"],
                "runout_m": row["runout_m"],
                "volume_class": row["scenario__volume_class_id"],
            },
        }
        for row in rows
    ]
    return {"type": "FeatureCollection", "features": features}


def trajectories_feature_collection(
    *, site: Site, fragmentation: bool, fences: bool, volume_class: int | None = None
) -> dict:
    """The kept sample of trajectories of the latest done analysis in one configuration, as
    GeoJSON LineStrings in EPSG:4326 (x, y; the height is dropped), one per fragment."""
    import json

    from django.contrib.gis.gdal import CoordTransform, SpatialReference

    from .pipeline import trajectories_path

    analysis = latest_done_analysis(site=site)
    features: list[dict] = []
    if analysis is None:
        return {"type": "FeatureCollection", "features": features}
    scenarios = analysis.scenarios.filter(fragmentation=fragmentation, fences=fences)
    if volume_class is not None:
        scenarios = scenarios.filter(volume_class_id=volume_class)
    transform = CoordTransform(SpatialReference(site.srid), SpatialReference(4326))
    from django.contrib.gis.geos import LineString

    for scenario in scenarios.select_related("volume_class").order_by("volume_class__order"):
        path = trajectories_path(scenario.pk)
        if not path.exists():
            continue
        data = json.loads(path.read_text())
        for line in data["lines"]:
            geom = LineString([(x, y) for x, y, _z in line["coords"]], srid=site.srid)
            geom.transform(transform)
            features.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "LineString",
                        "coordinates": [[round(x, 7), round(y, 7)] for x, y in geom.coords],
                    },
                    "properties": {
                        "volume_class": scenario.volume_class_id,
                        "volume_class_label": scenario.volume_class.label,
                        "release": line["release"],
                        "fragment": line["fragment"],
                    },
                }
            )
    return {"type": "FeatureCollection", "features": features}


def chunks_of(*, scenario: Scenario) -> QuerySet[Chunk]:
    return scenario.chunks.order_by("index")


# --------------------------------------------------------------------------------------------
# Risk history (RiskSnapshot rows, written by risk.reruns.risk_snapshots_write)
# --------------------------------------------------------------------------------------------


def section_risk_history(
    *, section: TrailSection, fragmentation: bool | None = None, fences: bool | None = None
) -> list[dict[str, Any]]:
    """A section's stored risk over time, oldest first, each with the versions it came from
    (analysis, MF table version, vulnerability fingerprint, scenario fingerprints). One query."""
    from .models import RiskSnapshot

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


__all__ = [
    "analyses_with_progress",
    "chunks_of",
    "deposits",
    "deposits_feature_collection",
    "trajectories_feature_collection",
    "fence_reduction",
    "latest_done_analysis",
    "progress_of",
    "scenarios_of",
    "section_qra",
    "section_risk_history",
    "site_detail",
    "site_list",
    "site_qra",
]
