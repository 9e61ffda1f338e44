"""Running a chunk of releases on a worker, and storing its result exactly once.

Delivery is at least once (docs/adr/0001-at-least-once-chunks.md): a chunk may run twice (a
duplicate delivery, a re-delivery after its worker died, the watchdog's re-send). Its result
is written in one transaction keyed by the chunk, after re-reading the chunk row ``FOR
UPDATE``: the first run to commit wins, a later one finds the chunk done and writes nothing.
Seeds are keyed by (scenario seed, global release index) inside the simulator, so a chunk's
numbers do not depend on which worker ran it, on how the scenario was split, or on how many
workers there are.

Faults (docs/adr/0012-faults-and-recovery.md): every start counts an attempt; past
``ROCKRISK_CHUNK_MAX_ATTEMPTS`` (a worker killed again and again, or a chunk that fails) the
chunk fails its analysis with a message, never an endless redelivery. A database or storage
outage is not the chunk's fault: those errors propagate, and the task retries them with
backoff; a retry that finds the chunk already stored checks its scenario's round and
dispatches again, in case the outage came between the store and those steps. A cancelled
analysis's chunks do not run, and a run that finishes after the cancel discards its result.

Functions here are services; ``risk.tasks`` only calls them with ids.
"""

from __future__ import annotations

import logging
import socket
import time

from celery.exceptions import SoftTimeLimitExceeded
from django.conf import settings
from django.db import InterfaceError, OperationalError, transaction
from django.db.models import F
from django.db.models.functions import Now
from django.utils import timezone

from risk.analyses import results, storage
from risk.analyses.inputs import scenario_chunk_inputs
from risk.analyses.models import Analysis, Chunk, Deposit, Scenario, SectionChunkResult
from risk.core.status import FINISHED, Status
from risk.pipeline.dispatch import dispatch
from risk.pipeline.finishing import chunk_fail, scenario_round_check
from risk.pipeline.heartbeat import heartbeat

__all__ = ["TRANSIENT_ERRORS", "chunk_run"]

logger = logging.getLogger(__name__)

#: Errors of the infrastructure, not of the chunk: the task retries them with backoff.
TRANSIENT_ERRORS = (OperationalError, InterfaceError)


def _claim(chunk: Chunk, worker: str) -> int | None:
    """Mark the chunk running (one more attempt, a fresh heartbeat); its attempts so far, or
    None when it is not to run (done, failed, cancelled meanwhile). Its times are the
    database's clock (``Now()``), which the watchdog compares them with: a worker host's own
    clock may be off (ADR 0012)."""
    claimed = Chunk.objects.filter(
        pk=chunk.pk, status__in=[Status.QUEUED, Status.SENT, Status.RUNNING]
    ).update(
        status=Status.RUNNING,
        attempts=F("attempts") + 1,
        worker=(worker or socket.gethostname())[:200],
        started=Now(),
        heartbeat=Now(),
    )
    if not claimed:
        return None
    return Chunk.objects.filter(pk=chunk.pk).values_list("attempts", flat=True).first()


def chunk_run(*, chunk_id: int, worker: str = "") -> str:
    """Simulate one chunk and store its result exactly once; ``worker`` names the Celery
    worker (its node name; the host name by default). Returns what happened."""
    from simulator import simulate

    chunk = _chunk_or_none(chunk_id)
    if chunk is None:
        return "gone"
    scenario = chunk.scenario
    analysis = scenario.analysis
    if chunk.status in FINISHED:
        if chunk.status == Status.DONE:
            # a retry or a duplicate of a chunk an earlier run stored: the steps after the
            # store may have been cut short (the database away right after the commit), so
            # take them again; both are idempotent
            scenario_round_check(scenario_id=scenario.pk)
            dispatch()
        return f"already {chunk.status}"
    if analysis.status in FINISHED or analysis.cancel_requested:
        Chunk.objects.filter(pk=chunk.pk).exclude(status=Status.DONE).update(
            status=Status.CANCELLED
        )
        return f"analysis {analysis.status}"
    attempts = _claim(chunk, worker)
    if attempts is None:
        return "not to run"
    limit = int(settings.ROCKRISK_CHUNK_MAX_ATTEMPTS)
    if attempts > limit:
        chunk_fail(
            chunk=chunk,
            message=(
                f"started {attempts - 1} times without finishing (its worker was killed or "
                f"it failed; ROCKRISK_CHUNK_MAX_ATTEMPTS = {limit}). Last error: "
                f"{chunk.error or 'none recorded'}"
            ),
        )
        dispatch()
        return "failed: too many attempts"
    Scenario.objects.filter(pk=scenario.pk, status=Status.QUEUED).update(
        status=Status.RUNNING, started=timezone.now()
    )
    started = time.perf_counter()
    try:
        with heartbeat(chunk.pk):
            terrain, releases, params, fences, lines, sections, weights = (
                scenario_chunk_inputs(scenario, chunk.release_start, chunk.n_releases)
            )
            result = simulate(
                terrain,
                releases,
                params,
                fences=fences,
                control_lines=lines,
                fragmentation=scenario.fragmentation,
                seed=scenario.seed,
                release_start=chunk.release_start,
                n_releases=chunk.n_releases,
                keep_trajectories=(
                    storage.TRAJECTORY_SAMPLE_RELEASES if chunk.release_start == 0 else 0
                ),
                keep_fragments=storage.TRAJECTORY_KEEP_FRAGMENTS,
            )
    except TRANSIENT_ERRORS:
        raise  # the database or the storage: retried by the task
    except SoftTimeLimitExceeded:
        message = f"over the soft time limit of {settings.CELERY_TASK_SOFT_TIME_LIMIT} s"
        _chunk_back_to_queue(chunk, attempts, limit, message)
        raise
    except Exception as exc:  # the chunk's own failure (bad input): no retry
        chunk_fail(chunk=chunk, message=f"{type(exc).__name__}: {exc}")
        dispatch()
        raise
    elapsed = time.perf_counter() - started
    stored = _store(chunk, scenario, result, sections, elapsed, weights)
    if stored == "stored":
        scenario_round_check(scenario_id=scenario.pk)
    dispatch()
    return stored


def _chunk_or_none(chunk_id: int) -> Chunk | None:
    """The chunk with its scenario, site, class and analysis; None when it no longer exists
    (its site or analysis was deleted while the task waited in the queue: nothing to do)."""
    chunk = (
        Chunk.objects.select_related(
            "scenario__site", "scenario__volume_class", "scenario__analysis"
        )
        .filter(pk=chunk_id)
        .first()
    )
    if chunk is None:
        logger.info("chunk %s no longer exists (its site or analysis was deleted)", chunk_id)
    return chunk


def _chunk_back_to_queue(chunk: Chunk, attempts: int, limit: int, message: str) -> None:
    if attempts >= limit:
        chunk_fail(chunk=chunk, message=message)
    else:
        Chunk.objects.filter(pk=chunk.pk, status=Status.RUNNING).update(
            status=Status.QUEUED, error=message[:2000]
        )
    dispatch()


def _store(chunk: Chunk, scenario: Scenario, result, sections, elapsed: float, weights) -> str:
    """Write the chunk's rows and outputs once, in one transaction under its row lock
    (``weights``: the releases' weights of a stratified allocation, or None)."""
    with transaction.atomic():
        locked = Chunk.objects.select_for_update().get(pk=chunk.pk)
        if locked.status == Status.DONE:
            return "duplicate discarded"
        analysis_status, cancelled = (
            Analysis.objects.filter(pk=scenario.analysis_id)
            .values_list("status", "cancel_requested")
            .get()
        )
        if analysis_status in FINISHED or cancelled:
            locked.status = Status.CANCELLED
            locked.save(update_fields=["status"])
            return "discarded: analysis cancelled"
        SectionChunkResult.objects.bulk_create(
            results.chunk_section_rows(result, sections, locked, scenario, weights)
        )
        results.chunk_output(result, locked).save()
        Deposit.objects.bulk_create(
            results.chunk_deposit_rows(result, scenario, locked), batch_size=2000
        )
        if locked.release_start == 0:
            Scenario.objects.filter(pk=scenario.pk).update(
                trajectories=storage.trajectories_sample(result, scenario)
            )
        locked.status = Status.DONE
        locked.elapsed_s = elapsed
        locked.error = ""
        locked.finished = timezone.now()
        locked.save(update_fields=["status", "elapsed_s", "error", "finished"])
        Scenario.objects.filter(pk=scenario.pk).update(
            chunks_done=F("chunks_done") + 1, releases_done=F("releases_done") + chunk.n_releases
        )
    return "stored"
