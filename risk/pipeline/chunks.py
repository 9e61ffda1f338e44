"""Running a chunk of releases, and finishing its scenario and its analysis.

Delivery is at least once (docs/adr/0001-at-least-once-chunks.md): a chunk may run twice (a
duplicate delivery, or a re-delivery after its worker died). Its result is written in one
transaction keyed by the chunk, after re-reading the chunk row ``FOR UPDATE``: the first run
to commit wins, a later one finds the chunk done and writes nothing. Seeds are keyed by
(scenario seed, global release index) inside the simulator, so a chunk's numbers do not depend
on which worker ran it, on how the scenario was split, or on how many workers there are.

Functions here are the services of the pipeline; ``risk.tasks`` only calls them with ids.
"""

from __future__ import annotations

import logging
import socket
import time

from django.db import transaction
from django.db.models import F
from django.utils import timezone

from risk.analyses import results, storage
from risk.analyses.inputs import scenario_inputs
from risk.analyses.models import Analysis, Chunk, Deposit, Scenario, SectionChunkResult
from risk.core.status import Status
from risk.qra.snapshots import risk_snapshots_write

__all__ = ["analysis_finalize_if_complete", "chunk_run", "scenario_finalize_if_complete"]

logger = logging.getLogger(__name__)


def chunk_run(*, chunk_id: int) -> str:
    """Simulate one chunk and store its result exactly once. Returns what happened."""
    from simulator import simulate

    chunk = Chunk.objects.select_related("scenario__site", "scenario__volume_class").get(
        pk=chunk_id
    )
    if chunk.status == Status.DONE:
        return "already done"
    scenario = chunk.scenario
    Chunk.objects.filter(pk=chunk.pk).exclude(status=Status.DONE).update(
        status=Status.RUNNING, attempts=F("attempts") + 1, worker=socket.gethostname()
    )
    Scenario.objects.filter(pk=scenario.pk, status=Status.QUEUED).update(
        status=Status.RUNNING, started=timezone.now()
    )
    started = time.perf_counter()
    try:
        terrain, releases, params, fences, lines, sections = scenario_inputs(scenario)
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
            keep_trajectories=storage.TRAJECTORY_SAMPLE_RELEASES if chunk.index == 0 else 0,
        )
    except Exception as exc:
        _chunk_failed(chunk, scenario, exc)
        raise
    elapsed = time.perf_counter() - started

    storage.chunk_rasters_save(chunk, result.rasters)
    if chunk.index == 0:
        storage.trajectories_write(result, scenario)

    with transaction.atomic():
        locked = Chunk.objects.select_for_update().get(pk=chunk.pk)
        if locked.status == Status.DONE:
            return "duplicate discarded"
        SectionChunkResult.objects.bulk_create(results.chunk_section_rows(result, sections, locked))
        Deposit.objects.bulk_create(
            results.chunk_deposit_rows(result, scenario, locked), batch_size=2000
        )
        locked.status = Status.DONE
        locked.elapsed_s = elapsed
        locked.error = ""
        locked.save(update_fields=["status", "elapsed_s", "error"])
        Scenario.objects.filter(pk=scenario.pk).update(chunks_done=F("chunks_done") + 1)
    scenario_finalize_if_complete(scenario_id=scenario.pk)
    return "stored"


def _chunk_failed(chunk: Chunk, scenario: Scenario, exc: Exception) -> None:
    message = f"{type(exc).__name__}: {exc}"[:2000]
    Chunk.objects.filter(pk=chunk.pk).exclude(status=Status.DONE).update(
        status=Status.FAILED, error=message
    )
    Scenario.objects.filter(pk=scenario.pk).update(status=Status.FAILED, error=message)
    Analysis.objects.filter(pk=scenario.analysis_id).update(
        status=Status.FAILED, error=message, finished=timezone.now()
    )


# --- finalising ----------------------------------------------------------------------------------
def scenario_finalize_if_complete(*, scenario_id: int) -> bool:
    """When every chunk is done, aggregate the chunks into SectionReach rows and rasters.

    Runs under a row lock on the scenario, so two workers finishing the last two chunks at the
    same time finalise once. Returns True when this call finalised it.
    """
    with transaction.atomic():
        scenario = Scenario.objects.select_for_update().select_related("site").get(pk=scenario_id)
        if scenario.status == Status.DONE:
            return False
        chunks = list(scenario.chunks.order_by("index"))
        if any(c.status != Status.DONE for c in chunks):
            return False
        results.scenario_reach_aggregate(scenario, chunks)
        results.scenario_rasters_aggregate(scenario, chunks)
        scenario.status = Status.DONE
        scenario.finished = timezone.now()
        scenario.chunks_done = len(chunks)
        scenario.elapsed_s = sum(c.elapsed_s or 0.0 for c in chunks)
        scenario.save(update_fields=["status", "finished", "chunks_done", "elapsed_s"])
    analysis_finalize_if_complete(analysis_id=scenario.analysis_id)
    return True


def analysis_finalize_if_complete(*, analysis_id: int) -> bool:
    """Mark the analysis done when all its scenarios are."""
    with transaction.atomic():
        analysis = Analysis.objects.select_for_update().get(pk=analysis_id)
        if analysis.status in (Status.DONE, Status.FAILED):
            return False
        if analysis.scenarios.exclude(status=Status.DONE).exists():
            return False
        analysis.status = Status.DONE
        analysis.finished = timezone.now()
        analysis.save(update_fields=["status", "finished"])
        # in the same transaction: whoever sees the analysis done sees its risk history too
        # (a magnitude-frequency change right after cannot slip in before the snapshots)
        _risk_snapshots_after(analysis)
    return True


def _risk_snapshots_after(analysis: Analysis) -> None:
    """Store the new QRA with its versions (the risk history), in a savepoint of the caller's
    transaction. A failure here is logged and rolled back to the savepoint: the analysis is
    done either way, and the next re-run writes the snapshots."""
    try:
        with transaction.atomic():
            risk_snapshots_write(site=analysis.site, reason=f"analysis {analysis.pk} finished")
    except Exception:
        logger.exception("risk snapshots of analysis %s not written", analysis.pk)
