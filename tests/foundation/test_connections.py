"""Database connections that cannot exhaust PostgreSQL: the development
server kept one connection per request thread for CONN_MAX_AGE = 60 s and 8 clients used up
PostgreSQL's 100. Connections are closed after each request unless DATABASE_CONN_MAX_AGE asks
otherwise (gunicorn: workers x threads long-lived connections, docs/deployment.md); every reused
connection is checked first (CONN_HEALTH_CHECKS)."""

import os
import secrets
from pathlib import Path

import pytest

from rockrisk.settings.env import database_from_url
from tests.foundation.subprocess_settings import settings_in_subprocess

ROOT = Path(__file__).resolve().parents[2]


def _database_settings(module: str, **env) -> dict:
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("DJANGO_", "DATABASE_"))}
    clean.update(
        DJANGO_SETTINGS_MODULE=module,
        SECRET_KEY=secrets.token_urlsafe(64),
        ALLOWED_HOSTS="rockrisk.example.org",
        **env,
    )
    return settings_in_subprocess(
        "{k: settings.DATABASES['default'][k] "
        "for k in ('CONN_MAX_AGE', 'CONN_HEALTH_CHECKS', 'NAME')}",
        clean,
    )


@pytest.mark.parametrize(
    "module, env, age",
    [
        ("rockrisk.settings.local", {}, 0),
        ("rockrisk.settings.local", {"DATABASE_CONN_MAX_AGE": "30"}, 30),
        ("rockrisk.settings.production", {}, 60),
        ("rockrisk.settings.production", {"DATABASE_CONN_MAX_AGE": "0"}, 0),
    ],
)
def test_connection_lifetime_comes_from_the_environment(module, env, age):
    database = _database_settings(module, **env)
    assert database["CONN_MAX_AGE"] == age
    assert database["CONN_HEALTH_CHECKS"] is True


def test_a_bad_lifetime_is_refused_at_start():
    from django.core.exceptions import ImproperlyConfigured

    with pytest.raises(ImproperlyConfigured, match="DATABASE_CONN_MAX_AGE"):
        database_from_url("postgis://u@h/db", conn_max_age=-1)
    assert database_from_url("postgis://u@h/db", conn_max_age=5)["CONN_MAX_AGE"] == 5
