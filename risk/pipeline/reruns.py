"""Scheduled re-runs of stale sites: re-simulate only the scenarios whose inputs changed.

A site is marked stale (``risk.sites.services.site_mark_stale``, with a reason) when a new
inventory is accepted, a magnitude-frequency version is activated, or its geometry or
parameters change.
The periodic task ``risk.rerun_stale_sites`` (celery beat, ``CELERY_BEAT_SCHEDULE``) calls
:func:`stale_sites_rerun`, which calls :func:`site_rerun` for each stale site that has been
analysed before.

How a re-run decides what to simulate: every scenario stores an *input fingerprint*
(``risk.analyses.fingerprints.scenario_fingerprint``), a sha256 over everything its simulation
depends on. Equal fingerprints give identical results (the pipeline is deterministic, ADR
0001), so:

- every scenario of the new matrix matches a scenario of the latest done analysis (a pure
  magnitude-frequency or vulnerability change): nothing is simulated and no analysis is
  created; the QRA, which always reads the active MF table and the current V, is recomputed
  and written as ``risk.qra.models.RiskSnapshot`` rows, and ``stale`` is cleared;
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

import logging
from dataclasses import asdict, dataclass
from typing import Any

from django.core.exceptions import ValidationError
from django.db import transaction

from risk.analyses import services as analyses
from risk.core.status import Status
from risk.pipeline.control import EstimateNeedsConfirmation, analysis_start
from risk.qra.snapshots import risk_snapshots_write
from risk.sites.models import Site

__all__ = ["RerunOutcome", "site_rerun", "stale_sites_rerun"]

logger = logging.getLogger(__name__)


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
    with transaction.atomic():
        # the lock serialises re-runs of one site: a second caller waits here, then sees the
        # analysis the first one created (busy) or the staleness it cleared (fresh)
        locked = Site.objects.select_for_update().get(pk=site.pk)
        if locked.analyses.filter(status__in=[Status.QUEUED, Status.RUNNING]).exists():
            return RerunOutcome(site_id=locked.pk, action="busy")
        if not locked.stale and not force:
            return RerunOutcome(site_id=locked.pk, action="fresh")
        reasons = list(locked.stale_reasons or [])
        matrix = analyses.scenario_matrix(site=locked)
        latest = locked.analyses.latest_done()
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

    # outside the site lock: the pilot of the scenarios to simulate takes seconds; the
    # start re-checks that the site is free under its own lock
    try:
        analysis = analysis_start(site=locked, user=user, trigger="scheduled", confirm=True)
    except EstimateNeedsConfirmation as exc:
        logger.warning("site %s not re-run: %s", locked.pk, exc.estimate.message)
        return RerunOutcome(site_id=locked.pk, action="refused")
    except analyses.AnalysisBusy:
        # another tick (or an admin) started one between the check above and now
        return RerunOutcome(site_id=locked.pk, action="busy")
    site.stale, site.stale_reasons = False, []
    scenarios = list(analysis.scenarios.all())
    reused = sum(1 for s in scenarios if s.reused_from_id)
    chunks = sum(s.chunks_total for s in scenarios)
    logger.info(
        "site %s: analysis %s, %d scenarios reused, %d to simulate (%d chunks in round 0)",
        locked.pk,
        analysis.pk,
        reused,
        len(scenarios) - reused,
        chunks,
    )
    return RerunOutcome(
        site_id=locked.pk,
        action="analysis",
        analysis_id=analysis.pk,
        reused=reused,
        simulated=len(scenarios) - reused,
        chunks_sent=chunks,
    )


def stale_sites_rerun() -> dict[str, dict]:
    """Re-run every stale site that has a done analysis (the periodic task's body).

    Sites never analysed are left to an admin's first "Analyse site" (a site being set up is
    stale from its creation). Errors of one site are logged and do not stop the others.
    Returns ``{site id: outcome}`` (JSON-able).
    """
    site_ids = [
        site.pk
        for site in Site.objects.filter(stale=True, analyses__status=Status.DONE)
        .distinct()
        .order_by("pk")
        # a person cancelled the last analysis: a person starts the next one
        if site.analyses.order_by("-created", "-id").values_list("status", flat=True).first()
        != Status.CANCELLED
    ]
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
