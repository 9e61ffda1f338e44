"""The Celery application of RockRisk, on the Redis broker.

Reliability is set deliberately (see docs/adr/0001-at-least-once-chunks.md): a task is
acknowledged only after it ran (``task_acks_late``), is re-queued when its worker dies
(``task_reject_on_worker_lost``), a worker reserves one task at a time
(``worker_prefetch_multiplier = 1``), and Redis re-delivers an unacknowledged task only after a
visibility timeout longer than any task's hard time limit. Tasks are therefore delivered at
least once; every task in ``risk.tasks`` is idempotent.
"""

import os

from celery import Celery

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "rockrisk.settings.local")

app = Celery("rockrisk")
app.config_from_object("django.conf:settings", namespace="CELERY")
app.autodiscover_tasks()


@app.task(name="rockrisk.ping")
def ping(value: str = "pong") -> str:
    """Return ``value``: the smallest round trip through broker, worker and result backend."""
    return value
