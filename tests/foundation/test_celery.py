"""A real Celery round trip: a worker process, the Redis broker and result backend."""

import pytest

from rockrisk.celery import ping

pytestmark = pytest.mark.celery_worker


def test_task_round_trip_through_a_worker_process(start_worker):
    worker = start_worker()
    result = ping.delay("rockfall")
    assert result.get(timeout=30) == "rockfall"
    assert worker.process.poll() is None  # the worker, not this process, ran it


def test_reliability_settings_are_deliberate(celery_app):
    conf = celery_app.conf
    assert conf.task_acks_late is True
    assert conf.task_reject_on_worker_lost is True
    assert conf.worker_prefetch_multiplier == 1
    assert conf.accept_content == ["json"]
    assert conf.broker_transport_options["visibility_timeout"] > conf.task_time_limit
    assert conf.task_soft_time_limit < conf.task_time_limit
    assert conf.beat_scheduler == "django_celery_beat.schedulers:DatabaseScheduler"
