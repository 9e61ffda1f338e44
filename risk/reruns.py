"""Scheduled re-runs of stale sites: re-simulate only the scenarios whose inputs changed.

A site is marked stale (``services.site_mark_stale``, with a reason) when a new inventory is
accepted, a magnitude-frequency version is activated, or its geometry or parameters change.
The periodic task ``risk.rerun_stale_sites`` (celery beat, ``CELERY_BEAT_SCHEDULE``) calls
:func:`stale_sites_rerun`, which calls :func:`site_rerun` for each stale site that has been
analysed before.

How a re-run decides what to simulate: every scenario stores an *input fingerprint*
(:func:`scenario_fingerprint`), a sha256 over everything its simulation depends on. Equal
fingerprints give identical results (the pipeline is deterministic, ADR 0001), so:

- every scenario of the new matrix matches a scenario of the latest done analysis (a pure
  magnitude-frequency or vulnerability change): nothing is simulated and no analysis is
  created; the QRA, which always reads the active MF table and the current V, is recomputed
  and written as :class:`~risk.models.RiskSnapshot` rows, and ``stale`` is cleared;
- otherwise a new analysis (``trigger="scheduled"``) is created. A scenario whose fingerprint
  equals a done scenario of the site *reuses* it: its result rows (SectionReach,
  SectionChunkResult, Deposit, ScenarioRaster) are **copied** into the new scenario, its chunk
  rows are created done (``attempts == 0``, no worker) and ``Scenario.reused_from`` names the
  source. Copies rather than links, so every reader keeps asking one question ("the rows of
  this analysis") and deleting an old analysis never breaks a newer one; the rows are small
  (reach per section, a sample of deposits). The raster GeoTIFFs are shared (written once,
  never modified), the trajectory sample file is copied. Only the changed scenarios get
  chunks sent to the workers.

At most one run per site at a time: :func:`site_rerun` locks the site row
(``SELECT ... FOR UPDATE``), then re-checks that no analysis is queued or running and that the
site is still stale, so two beat ticks (or a tick and an admin) cannot both start one.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

from django.core.exceptions import ValidationError
from django.db import transaction
from django.utils import timezone

from .models import (
    Chunk,
    Deposit,
    RiskSnapshot,
    Scenario,
    ScenarioRaster,
    SectionChunkResult,
    SectionReach,
    Site,
    Status,
    VolumeClass,
    Vulnerability,
)

logger = logging.getLogger(__name__)

#: Bump when the meaning of the simulation inputs changes (e.g. a simulator change that alters
#: results for the same inputs): every scenario then re-simulates once.
FINGERPRINT_SCHEMA = 2


# --------------------------------------------------------------------------------------------
# Fingerprints
# --------------------------------------------------------------------------------------------


_FILE_CHECKSUMS: dict[tuple[str, int, int], str] = {}


def file_checksum(field_file) -> str | None:
    """sha256 of a stored file's bytes (cached per path, size and modification time).

    None without a file; ``"missing:<name>"`` when the name points at nothing readable (the
    simulation would fail anyway, and the name still tells two files apart).
    """
    if not field_file:
        return None
    try:
        path = field_file.path
        stat = os.stat(path)
    except (OSError, ValueError, NotImplementedError):
        return f"missing:{field_file.name}"
    key = (path, stat.st_size, stat.st_mtime_ns)
    cached = _FILE_CHECKSUMS.get(key)
    if cached is None:
        digest = hashlib.sha256()
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
        cached = _FILE_CHECKSUMS[key] = digest.hexdigest()
    return cached


@dataclass(frozen=True)
class SiteInputs:
    """The site-level inputs of every scenario, in a canonical, JSON-able form."""

    srid: int
    dem: str | None  # sha256 of the DEM file
    landcover: str | None  # sha256 of the land-cover file, None without one
    sources: tuple  # (id, WKB hex, weight) by id
    sections: tuple  # (id, WKB hex) by id: crossings and the SectionReach rows depend on them
    fences: tuple  # (id, WKB hex, height m, capacity kJ) by id


def site_inputs(site: Site) -> SiteInputs:
    """Read the site's simulation inputs once (4 queries, plus the file checksums)."""
    return SiteInputs(
        srid=int(site.srid),
        dem=file_checksum(site.dem),
        landcover=file_checksum(site.landcover),
        sources=tuple(
            (s.pk, bytes(s.geom.wkb).hex(), float(s.weight))
            for s in site.source_areas.order_by("id")
        ),
        sections=tuple((s.pk, bytes(s.geom.wkb).hex()) for s in site.trail_sections.order_by("id")),
        fences=tuple(
            (f.pk, bytes(f.geom.wkb).hex(), float(f.height_m), float(f.capacity_kj))
            for f in site.fences.order_by("id")
        ),
    )


def _digest(payload: Any) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def scenario_fingerprint(
    *,
    inputs: SiteInputs,
    volume_class: VolumeClass,
    fragmentation: bool,
    fences: bool,
    parameters: dict,
    n_releases: int,
    chunk_size: int,
    seed: int,
) -> str:
    """sha256 (hex) over everything a scenario's simulation depends on.

    The DEM and land-cover checksums, the source geometries and weights, the trail sections
    (their ids and geometries: the crossings are computed for them), the fences (geometry,
    height, capacity) only when ``fences`` is on, the class's representative volumes, the
    simulator parameters, the fragmentation switch, ``n_releases``, ``chunk_size`` and the
    seed. Not the magnitude-frequency table, the vulnerability or the sections' exposure
    (visitors, widths, speeds): those change the risk, not the simulation.
    """
    payload = {
        "schema": FINGERPRINT_SCHEMA,
        "srid": inputs.srid,
        "dem": inputs.dem,
        "landcover": inputs.landcover,
        "sources": [list(s) for s in inputs.sources],
        "sections": [list(s) for s in inputs.sections],
        "fences_on": bool(fences),
        "fences": [list(f) for f in inputs.fences] if fences else [],
        "fragmentation": bool(fragmentation),
        "volume_class": volume_class.pk,
        "volumes": [float(v) for v in volume_class.representative_volumes],
        "parameters": parameters or {},
        "n_releases": int(n_releases),
        "chunk_size": int(chunk_size),
        "seed": int(seed),
    }
    return _digest(payload)


def vulnerability_version(
    *, site: Site | None = None, rows: Iterable[Vulnerability] | None = None
) -> str:
    """sha256 (hex) of a site's vulnerability rows (class, f range, V): the V version."""
    if rows is None:
        rows = Vulnerability.objects.filter(site=site)
    canonical = sorted(
        (r.volume_class_id, r.fragments_min, r.fragments_max or 0, float(r.value)) for r in rows
    )
    return _digest({"schema": FINGERPRINT_SCHEMA, "vulnerability": canonical})


# --------------------------------------------------------------------------------------------
# Re-runs
# --------------------------------------------------------------------------------------------


@dataclass
class RerunOutcome:
    """What :func:`site_rerun` did.

    ``action``: ``"busy"`` (an analysis is queued or running: nothing done), ``"fresh"`` (not
    stale), ``"risk_only"`` (nothing to simulate; the risk was recomputed), ``"analysis"`` (a
    new analysis: ``reused`` scenarios copied, ``simulated`` scenarios sent to the workers).
    """

    site_id: int
    action: str
    analysis_id: int | None = None
    reused: int = 0
    simulated: int = 0
    chunks_sent: int = 0
    snapshots: int = 0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _reasons_text(reasons: list) -> str:
    text = "; ".join(str(r.get("reason", r)) if isinstance(r, dict) else str(r) for r in reasons)
    return (text or "re-run")[:200]


def site_rerun(*, site: Site, force: bool = False, user=None) -> RerunOutcome:
    """Re-run a stale site: only the scenarios whose inputs changed.

    Does nothing while the site has an analysis queued or running, or when it is not stale
    (unless ``force``). The chunks of the scenarios to simulate are sent after commit.
    Raises ``ValidationError`` when the site cannot be analysed (no classes or sources).
    """
    from . import pipeline, services
    from .selectors import latest_done_analysis

    with transaction.atomic():
        # the lock serialises re-runs of one site: a second caller waits here, then sees the
        # analysis the first one created (busy) or the staleness it cleared (fresh)
        locked = Site.objects.select_for_update().get(pk=site.pk)
        if locked.analyses.filter(status__in=[Status.QUEUED, Status.RUNNING]).exists():
            return RerunOutcome(site_id=locked.pk, action="busy")
        if not locked.stale and not force:
            return RerunOutcome(site_id=locked.pk, action="fresh")
        reasons = list(locked.stale_reasons or [])
        matrix = services.scenario_matrix(site=locked)
        latest = latest_done_analysis(site=locked)
        done = {}
        if latest is not None:
            done = {
                (s.volume_class_id, s.fragmentation, s.fences): s.input_fingerprint
                for s in latest.scenarios.filter(status=Status.DONE)
            }
        unchanged = latest is not None and all(
            s.input_fingerprint
            and done.get((s.volume_class_id, s.fragmentation, s.fences)) == s.input_fingerprint
            for s in matrix
        )
        if unchanged:
            # a pure magnitude-frequency / vulnerability (or no-op) change: the QRA reads the
            # active table and the current V, so recomputing it is all there is to do
            written = risk_snapshots_write(site=locked, reason=_reasons_text(reasons))
            Site.objects.filter(pk=locked.pk).update(stale=False, stale_reasons=[])
            site.stale, site.stale_reasons = False, []
            logger.info("site %s: risk recomputed, nothing re-simulated", locked.pk)
            return RerunOutcome(
                site_id=locked.pk, action="risk_only", analysis_id=latest.pk, snapshots=written
            )

        analysis = services.analysis_request(site=locked, user=user, trigger="scheduled")
        site.stale, site.stale_reasons = False, []
        reused = 0
        scenarios = list(analysis.scenarios.all())
        for scenario in scenarios:
            source = _reusable_scenario(scenario)
            if source is not None:
                scenario_results_copy(source=source, target=scenario)
                reused += 1
        sent = pipeline.analysis_enqueue(analysis.id)
        if sent == 0:
            pipeline.analysis_finalize_if_complete(analysis_id=analysis.id)
        logger.info(
            "site %s: analysis %s, %d scenarios reused, %d to simulate (%d chunks)",
            locked.pk,
            analysis.pk,
            reused,
            len(scenarios) - reused,
            sent,
        )
        return RerunOutcome(
            site_id=locked.pk,
            action="analysis",
            analysis_id=analysis.pk,
            reused=reused,
            simulated=len(scenarios) - reused,
            chunks_sent=sent,
        )


def _reusable_scenario(scenario: Scenario) -> Scenario | None:
    """The most recent done scenario of the site with the same configuration and inputs."""
    if not scenario.input_fingerprint:
        return None
    return (
        Scenario.objects.filter(
            site_id=scenario.site_id,
            volume_class_id=scenario.volume_class_id,
            fragmentation=scenario.fragmentation,
            fences=scenario.fences,
            input_fingerprint=scenario.input_fingerprint,
            status=Status.DONE,
            chunks_total=scenario.chunks_total,
        )
        .exclude(analysis_id=scenario.analysis_id)
        .order_by("-finished", "-id")
        .first()
    )


def scenario_results_copy(*, source: Scenario, target: Scenario) -> None:
    """Give ``target`` (queued, same fingerprint) the results of ``source`` (done).

    Its chunks become done without running (attempts 0, no worker); the result rows are
    copied chunk index by chunk index; the rasters' GeoTIFFs are shared.
    """
    from .pipeline import trajectories_path

    now = timezone.now()
    new_chunks = {c.index: c.pk for c in Chunk.objects.filter(scenario=target)}
    old_index = dict(Chunk.objects.filter(scenario=source).values_list("pk", "index"))
    if sorted(new_chunks) != sorted(old_index.values()):
        raise ValueError(f"scenario {source.pk} and {target.pk} are not chunked alike")
    chunk_of = {old: new_chunks[index] for old, index in old_index.items()}

    SectionChunkResult.objects.bulk_create(
        SectionChunkResult(
            chunk_id=chunk_of[row["chunk_id"]],
            section_id=row["section_id"],
            counts=row["counts"],
            width_sum=row["width_sum"],
            n_releases=row["n_releases"],
        )
        for row in SectionChunkResult.objects.filter(chunk__scenario=source).values()
    )
    SectionReach.objects.bulk_create(
        SectionReach(
            scenario=target,
            section_id=r.section_id,
            n_releases=r.n_releases,
            distribution=r.distribution,
            mean_width=r.mean_width,
            reach_probability=r.reach_probability,
            chunk_reach=r.chunk_reach,
        )
        for r in SectionReach.objects.filter(scenario=source)
    )
    Deposit.objects.bulk_create(
        (
            Deposit(
                scenario=target,
                chunk_id=chunk_of[d.chunk_id],
                geom=d.geom,
                volume_m3=d.volume_m3,
                release=d.release,
                generation=d.generation,
                status=d.status,
                runout_m=d.runout_m,
            )
            for d in Deposit.objects.filter(scenario=source).order_by("id")
        ),
        batch_size=2000,
    )
    ScenarioRaster.objects.bulk_create(
        ScenarioRaster(
            scenario=target,
            kind=r.kind,
            file=r.file.name,
            min_value=r.min_value,
            max_value=r.max_value,
        )
        for r in ScenarioRaster.objects.filter(scenario=source)
    )
    trajectories = trajectories_path(source.pk)
    if trajectories.exists():
        destination = trajectories_path(target.pk)
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(trajectories, destination)

    Chunk.objects.filter(scenario=target).update(status=Status.DONE, finished=now, error="")
    Scenario.objects.filter(pk=target.pk).update(
        status=Status.DONE,
        chunks_done=len(new_chunks),
        started=now,
        finished=now,
        elapsed_s=0.0,  # nothing computed in this analysis
        reused_from=source,
    )


def stale_sites_rerun() -> dict[str, dict]:
    """Re-run every stale site that has a done analysis (the periodic task's body).

    Sites never analysed are left to an admin's first "Analyse site" (a site being set up is
    stale from its creation). Errors of one site are logged and do not stop the others.
    Returns ``{site id: outcome}`` (JSON-able).
    """
    site_ids = list(
        Site.objects.filter(stale=True, analyses__status=Status.DONE)
        .distinct()
        .order_by("pk")
        .values_list("pk", flat=True)
    )
    outcomes: dict[str, dict] = {}
    for site_id in site_ids:
        try:
            outcome = site_rerun(site=Site.objects.get(pk=site_id))
            outcomes[str(site_id)] = outcome.as_dict()
        except ValidationError as exc:
            logger.warning("site %s cannot be re-run: %s", site_id, "; ".join(exc.messages))
            outcomes[str(site_id)] = {
                "site_id": site_id,
                "action": "error",
                "error": "; ".join(exc.messages),
            }
        except Exception as exc:  # one broken site must not stop the others
            logger.exception("re-run of site %s failed", site_id)
            outcomes[str(site_id)] = {"site_id": site_id, "action": "error", "error": str(exc)}
    return outcomes


# --------------------------------------------------------------------------------------------
# Risk history
# --------------------------------------------------------------------------------------------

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
    from .selectors import CONFIGURATIONS, site_qra

    latest = {
        (s.section_id, s.fragmentation, s.fences): s
        for s in RiskSnapshot.objects.filter(site=site)
        .order_by("section_id", "fragmentation", "fences", "-created", "-id")
        .distinct("section_id", "fragmentation", "fences")
    }
    rows = []
    for fragmentation, fences in CONFIGURATIONS:
        qra = site_qra(site=site, fragmentation=fragmentation, fences=fences)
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


__all__ = [
    "FINGERPRINT_SCHEMA",
    "RerunOutcome",
    "SiteInputs",
    "file_checksum",
    "risk_snapshots_write",
    "scenario_fingerprint",
    "scenario_results_copy",
    "site_inputs",
    "site_rerun",
    "stale_sites_rerun",
    "vulnerability_version",
]
