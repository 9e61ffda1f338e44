"""Sending Celery tasks by their registered name, once the current transaction commits.

Services enqueue work through :func:`send` and :func:`send_each` and never import
``risk.tasks`` (the tasks import the services: HackSoft's rule, and no import circle). The
names below are the tasks ``risk.tasks`` registers; ``tests/risk/core/test_core.py`` checks
each is registered. Routing (``task_routes``) applies to tasks sent by name as to ``.delay``.
"""

from __future__ import annotations

from collections.abc import Iterable

from celery import current_app
from django.db import transaction

RUN_CHUNK = "risk.run_chunk"
RERUN_STALE_SITES = "risk.rerun_stale_sites"
PIPELINE_WATCHDOG = "risk.pipeline_watchdog"
CALIBRATION_EVALUATE = "risk.calibration_evaluate"
CALIBRATION_ADVANCE = "risk.calibration_advance"

TASK_NAMES = (
    RUN_CHUNK,
    RERUN_STALE_SITES,
    PIPELINE_WATCHDOG,
    CALIBRATION_EVALUATE,
    CALIBRATION_ADVANCE,
)


def send(task_name: str, *args) -> None:
    """Send ``task_name(*args)`` after the current transaction commits (now, outside one)."""
    send_each(task_name, [args])


def send_each(task_name: str, calls: Iterable) -> None:
    """Send ``task_name`` once per entry of ``calls`` (an argument tuple, or one argument such
    as an id), in order, after the current transaction commits."""
    argument_lists = [tuple(c) if isinstance(c, tuple | list) else (c,) for c in calls]

    def _send() -> None:
        for args in argument_lists:
            current_app.send_task(task_name, args=args)

    transaction.on_commit(_send)
