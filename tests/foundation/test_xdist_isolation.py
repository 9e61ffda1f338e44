"""Two test processes (pytest-xdist, ``scripts/test.sh -n 2``) share nothing they could
trip over: each has its own test database (pytest-django), Redis databases for broker,
results and cache, and media folder (``rockrisk.settings.env.per_test_worker``), and the
processes its tests start (Celery workers, beat, gunicorn) use the same ones."""

from __future__ import annotations

import pytest
from django.core.exceptions import ImproperlyConfigured

from rockrisk.settings.env import per_test_worker, redis_database_shifted
from tests.conftest import XDIST_WORKER
from tests.foundation.subprocess_settings import settings_in_subprocess

URLS = ("CELERY_BROKER_URL", "CELERY_RESULT_BACKEND", "ROCKRISK_CACHE_URL")


def test_the_redis_database_moves_and_wraps_round():
    assert redis_database_shifted("redis://127.0.0.1:6379/15", -1) == "redis://127.0.0.1:6379/14"
    assert redis_database_shifted("redis://127.0.0.1:6379/0", -1) == "redis://127.0.0.1:6379/15"
    assert redis_database_shifted("redis://:pw@redis:6380", -2) == "redis://:pw@redis:6380/14"
    with pytest.raises(ImproperlyConfigured, match="redis://"):
        redis_database_shifted("memory://", -1)
    with pytest.raises(ImproperlyConfigured, match="a number"):
        redis_database_shifted("redis://127.0.0.1:6379/tests", -1)


def test_each_worker_gets_its_own_redis_databases_and_media_folder():
    environ = {"PYTEST_XDIST_WORKER": "gw1", "CELERY_BROKER_URL": "redis://127.0.0.1:6379/15"}
    per_test_worker(environ, urls=URLS, media_root="/srv/test-media")
    assert environ == {
        "PYTEST_XDIST_WORKER": "gw1",
        "CELERY_BROKER_URL": "redis://127.0.0.1:6379/14",  # results and cache follow it
        "MEDIA_ROOT": "/srv/test-media/gw1",
        "ROCKRISK_TEST_WORKER": "gw1",
    }
    # a process started by a test inherits the moved values: it keeps them as they are
    child = dict(environ, CELERY_BROKER_URL="redis://127.0.0.1:40123/0")
    per_test_worker(child, urls=URLS, media_root="/srv/test-media")
    assert child["CELERY_BROKER_URL"] == "redis://127.0.0.1:40123/0"
    assert child["MEDIA_ROOT"] == "/srv/test-media/gw1"


def test_given_urls_move_with_the_worker_and_gw0_keeps_them():
    given = {name: "redis://127.0.0.1:6379/3" for name in URLS}
    second = dict(given, PYTEST_XDIST_WORKER="gw1", MEDIA_ROOT="/data/media")
    per_test_worker(second, urls=URLS, media_root="/srv/test-media")
    assert {second[name] for name in URLS} == {"redis://127.0.0.1:6379/2"}
    assert second["MEDIA_ROOT"] == "/data/media/gw1"
    first = dict(given, PYTEST_XDIST_WORKER="gw0")
    per_test_worker(first, urls=URLS, media_root="/srv/test-media")
    assert {first[name] for name in URLS} == {"redis://127.0.0.1:6379/3"}
    assert first["MEDIA_ROOT"] == "/srv/test-media/gw0"


def test_without_xdist_nothing_changes():
    environ = {"CELERY_BROKER_URL": "redis://127.0.0.1:6379/15", "PYTEST_XDIST_WORKER": ""}
    per_test_worker(environ, urls=URLS, media_root="/srv/test-media")
    assert environ == {"CELERY_BROKER_URL": "redis://127.0.0.1:6379/15", "PYTEST_XDIST_WORKER": ""}
    with pytest.raises(ImproperlyConfigured, match="gw0, gw1"):
        per_test_worker({"PYTEST_XDIST_WORKER": "main"}, urls=URLS, media_root="/m")


@pytest.mark.django_db  # the test database exists (pytest-django makes only those a test asks for)
def test_this_process_and_its_workers_use_this_workers_database_redis_and_media(
    settings, celery_app, worker_env
):
    """The settings of this test process, Celery's connection, and the settings a worker
    process started with ``worker_env`` reads (a real ``python`` with Django's settings)."""
    database = settings.DATABASES["default"]["NAME"]
    redis_db = int(settings.CELERY_BROKER_URL.rsplit("/", 1)[1])
    if XDIST_WORKER:
        assert database.endswith(f"_{XDIST_WORKER}")
        assert settings.MEDIA_ROOT.name == XDIST_WORKER
    assert celery_app.conf.broker_url == settings.CELERY_BROKER_URL
    assert celery_app.conf.result_backend == settings.CELERY_RESULT_BACKEND
    with celery_app.connection_for_write() as conn:
        assert conn.default_channel.client.connection_pool.connection_kwargs["db"] == redis_db
    seen = settings_in_subprocess(
        "[settings.DATABASES['default']['NAME'], settings.CELERY_BROKER_URL, "
        "settings.CELERY_RESULT_BACKEND, settings.CACHES['default']['LOCATION'], "
        "str(settings.MEDIA_ROOT)]",
        worker_env,
    )
    assert seen == [
        database,
        settings.CELERY_BROKER_URL,
        settings.CELERY_RESULT_BACKEND,
        settings.CACHES["default"]["LOCATION"],
        str(settings.MEDIA_ROOT),
    ]
