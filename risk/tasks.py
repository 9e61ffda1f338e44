"""Celery tasks of the risk app: they take ids and call the pipeline's services.

Delivery is at least once (acks late, re-queued when a worker dies); every task is idempotent.
"""

from celery import shared_task

from . import pipeline


@shared_task(name="risk.run_chunk", acks_late=True, reject_on_worker_lost=True)
def run_chunk(chunk_id: int) -> str:
    """Simulate one chunk of releases of a scenario and store its result once."""
    return pipeline.chunk_run(chunk_id=chunk_id)
