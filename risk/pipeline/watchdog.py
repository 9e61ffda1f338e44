"""The watchdog: no analysis stuck, none lost (celery beat, every ROCKRISK_WATCHDOG_INTERVAL_S;
docs/adr/0012-faults-and-recovery.md).

Each sweep:

- a ``running`` chunk whose heartbeat is older than ``ROCKRISK_STALE_AFTER_S`` lost its worker
  (SIGKILL, a host gone): it is queued again, or fails its analysis once it has used its
  ``ROCKRISK_CHUNK_MAX_ATTEMPTS``;
- a ``sent`` chunk not started after ``ROCKRISK_RESEND_AFTER_S`` lost its message (Redis
  restarted, a worker died with it reserved): it is queued again;
- a running analysis with nothing queued or in flight (a step lost in a crash) has its
  scenarios' rounds checked again, which finishes them or plans their next round;
- then it dispatches.

Every action is idempotent: a chunk sent twice counts once (ADR 0001). Ages are measured on
the database's clock, which also stamped the heartbeats and the sends (``Now()``): the hosts
of the workers, of the dispatchers and of the beat need not agree on the time.
"""

from __future__ import annotations

import logging
from datetime import timedelta

from django.conf import settings
from django.db import transaction
from django.db.models import Q
from django.db.models.functions import Now

from risk.analyses.models import Chunk, Scenario
from risk.core.status import FINISHED, Status
from risk.pipeline.control import analyses_stuck
from risk.pipeline.dispatch import dispatch
from risk.pipeline.finishing import analysis_finalize_if_complete, chunk_fail, scenario_round_check

__all__ = ["sweep"]

logger = logging.getLogger(__name__)


def sweep() -> dict:
    """One round of the watchdog; returns what it did (JSON-able)."""
    stale = Now() - timedelta(seconds=int(settings.ROCKRISK_STALE_AFTER_S))
    unsent = Now() - timedelta(seconds=int(settings.ROCKRISK_RESEND_AFTER_S))
    limit = int(settings.ROCKRISK_CHUNK_MAX_ATTEMPTS)
    report = {"lost": 0, "resent": 0, "failed": 0, "rechecked": 0, "dispatched": 0}

    lost = Chunk.objects.filter(status=Status.RUNNING).filter(
        Q(heartbeat__lt=stale) | Q(heartbeat__isnull=True, started__lt=stale)
    )
    for chunk in lost.select_related("scenario"):
        message = (
            f"its worker {chunk.worker or '?'} went silent (no heartbeat since "
            f"{(chunk.heartbeat or chunk.started):%H:%M:%S})"
        )
        if chunk.attempts >= limit:
            chunk_fail(chunk=chunk, message=f"{message}; attempts used: {chunk.attempts}")
            report["failed"] += 1
        else:
            with transaction.atomic():
                report["lost"] += Chunk.objects.filter(
                    pk=chunk.pk, status=Status.RUNNING, heartbeat=chunk.heartbeat
                ).update(status=Status.QUEUED, error=message)
            logger.warning("chunk %s: %s; queued again", chunk.pk, message)

    report["resent"] = Chunk.objects.filter(status=Status.SENT, sent__lt=unsent).update(
        status=Status.QUEUED, error="sent but never started (message lost?); sent again"
    )

    for analysis_id in analyses_stuck():
        pending = Scenario.objects.filter(analysis_id=analysis_id).exclude(status__in=FINISHED)
        for scenario_id in pending.values_list("pk", flat=True):
            scenario_round_check(scenario_id=scenario_id)
            report["rechecked"] += 1
        analysis_finalize_if_complete(analysis_id=analysis_id)

    report["dispatched"] = dispatch()
    if any(report[k] for k in ("lost", "resent", "failed", "rechecked")):
        logger.info("watchdog: %s", report)
    return report
