"""A running chunk's heartbeat: proof of life for the watchdog (ADR 0012).

While a chunk simulates (the kernel runs without the GIL and writes nothing), a thread of
the worker process stamps ``Chunk.heartbeat`` every ``ROCKRISK_HEARTBEAT_S`` seconds. When the
worker dies (SIGKILL, a lost host) the stamps stop and the watchdog sends the chunk again
after ``ROCKRISK_STALE_AFTER_S``, instead of waiting for the broker's visibility timeout. A
failed stamp (the database away for a while) is skipped, not fatal. The stamp is the
database's clock (``Now()``), the one the watchdog compares it with, so a worker host whose
clock is off is neither taken for dead nor kept alive by it.
"""

from __future__ import annotations

import logging
import threading
from contextlib import contextmanager

from django.conf import settings
from django.db import connections
from django.db.models.functions import Now

from risk.analyses.models import Chunk
from risk.core.status import Status

__all__ = ["heartbeat"]

logger = logging.getLogger(__name__)


def _beat(chunk_id: int, stop: threading.Event, period: float) -> None:
    try:
        while not stop.wait(period):
            try:
                Chunk.objects.filter(pk=chunk_id, status=Status.RUNNING).update(heartbeat=Now())
            except Exception:  # the database away for a while: try again next beat
                logger.warning("heartbeat of chunk %s not written", chunk_id, exc_info=True)
                connections.close_all()
    finally:
        connections.close_all()  # this thread's own connection


@contextmanager
def heartbeat(chunk_id: int):
    """Stamp the chunk's heartbeat from a thread while the block runs."""
    stop = threading.Event()
    thread = threading.Thread(
        target=_beat,
        args=(chunk_id, stop, float(settings.ROCKRISK_HEARTBEAT_S)),
        name=f"heartbeat-{chunk_id}",
        daemon=True,
    )
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=10)
