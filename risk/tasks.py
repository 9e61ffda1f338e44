"""Celery tasks of the risk app: thin, they take ids and call one service each.

Delivery is at least once (acks late, re-queued when a worker dies); every task is idempotent.
The services send these by name (``risk.core.queue``) and never import this module. A chunk
that meets a database or storage outage (``chunks.TRANSIENT_ERRORS``) is retried with
exponential backoff instead of being acknowledged as failed (docs/adr/0012).
"""

from celery import shared_task
from django.conf import settings

from risk.calibration import services as calibration
from risk.core import queue
from risk.pipeline import chunks, reruns, watchdog

#: Backoff of the retries after a transient error: 2, 4, 8, ... s (each a random fraction of
#: it), at most ROCKRISK_RETRY_BACKOFF_MAX_S (60 s) apart, 15 times: about 10 minutes.
RETRY = dict(
    autoretry_for=chunks.TRANSIENT_ERRORS,
    retry_backoff=2,
    retry_backoff_max=int(settings.ROCKRISK_RETRY_BACKOFF_MAX_S),
    retry_jitter=True,
    max_retries=15,
)


@shared_task(name=queue.RUN_CHUNK, bind=True, acks_late=True, reject_on_worker_lost=True, **RETRY)
def run_chunk(self, chunk_id: int) -> str:
    """Simulate one chunk of releases of a scenario and store its result once."""
    return chunks.chunk_run(chunk_id=chunk_id, worker=self.request.hostname or "")


@shared_task(name=queue.PIPELINE_WATCHDOG, acks_late=True, ignore_result=True)
def pipeline_watchdog() -> dict:
    """Periodic (celery beat): re-send lost chunks, fail exhausted ones, dispatch."""
    return watchdog.sweep()


@shared_task(name=queue.RERUN_STALE_SITES, acks_late=True, reject_on_worker_lost=True)
def rerun_stale_sites() -> dict:
    """Periodic (celery beat, ``CELERY_BEAT_SCHEDULE``): re-run the stale sites, only the
    scenarios whose inputs changed. Idempotent: each site is re-checked under a row lock."""
    return reruns.stale_sites_rerun()


@shared_task(name=queue.CALIBRATION_EVALUATE, acks_late=True, reject_on_worker_lost=True)
def calibration_evaluate(evaluation_id: int) -> str:
    """Score one parameter set of a calibration run, store it once, and, when its batch is
    complete, plan and send the next batch (``risk.calibration.services``)."""
    return calibration.evaluation_run(evaluation_id=evaluation_id)


@shared_task(name=queue.CALIBRATION_ADVANCE, acks_late=True, reject_on_worker_lost=True)
def calibration_advance(run_id: int) -> int:
    """Resume a calibration run: re-send its pending evaluations or plan the next batch."""
    return calibration.calibration_enqueue(run_id=run_id)
