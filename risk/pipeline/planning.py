"""Planning a scenario's next round: its chunks, sized by their expected cost (ADR 0011).

A round ends at ``risk.core.rounds.next_round_releases`` releases (the first
``min_releases``, then doubling). Its releases are cut into chunks of whole batches of
``scenario.chunk_size`` releases, each about ``ROCKRISK_CHUNK_SECONDS`` of compute at the
scenario's cost per release (the pilot's, then the done chunks' mean), so that no task comes
near the Celery time limits whatever the block volume. How the releases are cut changes no
result (the statistics are kept per batch; ADR 0001, ADR 0011).
"""

from __future__ import annotations

import math

from django.conf import settings

from risk.analyses.models import Chunk, Scenario
from risk.core.rounds import StopRule, next_round_releases
from risk.core.status import Status

__all__ = ["chunk_releases", "round_chunks_create"]


def chunk_releases(scenario: Scenario, seconds_per_release: float | None) -> int:
    """Releases per chunk: whole batches, about ``chunk_seconds`` of compute (s; site parameter
    ``chunk_seconds``, default ROCKRISK_CHUNK_SECONDS); one batch when the cost is unknown."""
    batch = int(scenario.chunk_size)
    target = float(
        (scenario.parameters or {}).get("chunk_seconds", settings.ROCKRISK_CHUNK_SECONDS)
    )
    if (
        not seconds_per_release
        or seconds_per_release <= 0
        or not math.isfinite(seconds_per_release)
    ):
        return batch
    batches = max(1, int(target / (seconds_per_release * batch)))
    return batches * batch


def round_chunks_create(scenario: Scenario) -> int:
    """Create the chunks of the scenario's next round (queued) and move its
    ``releases_planned`` to the round's end; returns the chunks created (0 when every release
    is planned). The caller holds the scenario's row lock."""
    rule = StopRule.from_dict(scenario.stop_rule or {})
    start = int(scenario.releases_planned)
    end = next_round_releases(start, int(scenario.n_releases), rule)
    if end <= start:
        return 0
    size = chunk_releases(scenario, scenario.cost_per_release_s)
    index = scenario.chunks.count()
    round_index = (
        scenario.chunks.order_by("-round").values_list("round", flat=True).first() or 0
    ) + (1 if index else 0)
    chunks = []
    position = start
    while position < end:
        n = min(size, end - position)
        chunk = Chunk(
            scenario=scenario,
            index=index,
            release_start=position,
            n_releases=n,
            status=Status.QUEUED,
            round=round_index,
        )
        chunk.full_clean(validate_constraints=False)
        chunks.append(chunk)
        index += 1
        position += n
    Chunk.objects.bulk_create(chunks, batch_size=2000)
    Scenario.objects.filter(pk=scenario.pk).update(releases_planned=end, chunks_total=index)
    scenario.releases_planned, scenario.chunks_total = end, index
    return len(chunks)
