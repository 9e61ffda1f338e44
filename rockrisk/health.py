"""``/healthz``: 200 only when the database and the broker both answer."""

from django.conf import settings
from django.db import connection
from django.http import JsonResponse
from django.views.decorators.cache import never_cache
from django.views.decorators.http import require_GET
from kombu import Connection


def database_ok() -> tuple[bool, str]:
    """Run ``SELECT 1`` and ask PostGIS its version: (ok, detail)."""
    try:
        with connection.cursor() as cursor:
            cursor.execute("SELECT postgis_lib_version()")
            (version,) = cursor.fetchone()
        return True, f"postgis {version}"
    except Exception as exc:  # any failure means "down"; the message says why
        return False, f"{type(exc).__name__}: {exc}"


def broker_ok(url: str | None = None, timeout: float = 2.0) -> tuple[bool, str]:
    """Open a connection to the Celery broker within ``timeout`` seconds: (ok, detail)."""
    url = url or settings.CELERY_BROKER_URL
    try:
        with Connection(url, connect_timeout=timeout, transport_options={"max_retries": 0}) as conn:
            conn.ensure_connection(max_retries=0, timeout=timeout)
        return True, "ok"
    except Exception as exc:
        return False, f"{type(exc).__name__}: {exc}"


@never_cache
@require_GET
def healthz(request):
    """Report each dependency; 503 naming the failed ones when any is down."""
    db_up, db_detail = database_ok()
    broker_up, broker_detail = broker_ok()
    checks = {
        "database": {"ok": db_up, "detail": db_detail},
        "broker": {"ok": broker_up, "detail": broker_detail},
    }
    failed = [name for name, check in checks.items() if not check["ok"]]
    status = 200 if not failed else 503
    return JsonResponse(
        {"status": "ok" if not failed else "fail", "failed": failed, "checks": checks},
        status=status,
    )
