"""HTTP Basic with its wrong passwords throttled per client (issue 12, failure 7).

Each Basic request hashes a password (about 0.1-1 s of CPU with Django's hashers), and nothing
limited wrong ones. DRF's throttle classes cannot: they run after authentication, so every
wrong password would still be hashed, and answered 401 before any throttle is asked. Here the
authentication itself counts a client's failures in Django's cache (Redis, shared by every web
process) and, past ROCKRISK_BASIC_AUTH_FAILURE_RATE, answers its Basic attempts 429 with
Retry-After before any password is checked, the right one included, until the window moves on.
Sessions (the map) and other clients are not affected.

A module of its own: DRF imports the authentication classes while ``rest_framework.views``
loads, so this one must not import views or routers (``risk.api.authentication`` does).
"""

from __future__ import annotations

import logging
import math
import time

from django.conf import settings
from django.core.cache import cache
from django.core.exceptions import ImproperlyConfigured
from rest_framework.authentication import BasicAuthentication
from rest_framework.exceptions import AuthenticationFailed, Throttled
from rest_framework.throttling import BaseThrottle

__all__ = ["BasicAuthFailures", "ThrottledBasicAuthentication", "failure_rate"]

logger = logging.getLogger(__name__)

#: ROCKRISK_BASIC_AUTH_FAILURE_RATE's periods ("10/min"), in seconds.
PERIODS = {"s": 1, "sec": 1, "m": 60, "min": 60, "h": 3600, "hour": 3600, "d": 86400, "day": 86400}


def failure_rate() -> tuple[int, int]:
    """(failures, seconds) of ROCKRISK_BASIC_AUTH_FAILURE_RATE ("10/min": 10 per 60 s)."""
    text = settings.ROCKRISK_BASIC_AUTH_FAILURE_RATE
    count, _sep, period = str(text).partition("/")
    try:
        failures, seconds = int(count), PERIODS[period.strip().lower()]
    except (ValueError, KeyError):
        failures = seconds = 0
    if failures <= 0 or seconds <= 0:
        raise ImproperlyConfigured(
            f"ROCKRISK_BASIC_AUTH_FAILURE_RATE={text!r}: use failures per period, e.g. 10/min "
            f"(periods: s, min, hour, day)"
        )
    return failures, seconds


class BasicAuthFailures:
    """The recent failed Basic logins of one client (its address as DRF's throttles see it:
    REMOTE_ADDR, or X-Forwarded-For behind ``NUM_PROXIES`` proxies) in Django's cache."""

    def __init__(self, request):
        self.key = f"basic-auth-failures:{BaseThrottle().get_ident(request)}"
        self.limit, self.window = failure_rate()

    def _recent(self, now: float) -> list[float]:
        return [t for t in cache.get(self.key, []) if t > now - self.window]

    def wait(self) -> int | None:
        """Seconds until this client may try a password again; None when it may now."""
        now = time.time()
        recent = self._recent(now)
        if len(recent) < self.limit:
            return None
        return max(1, math.ceil(recent[-self.limit] + self.window - now))

    def record(self) -> None:
        # read-modify-write: two processes at once may each miss the other's failure, which
        # lets a client a failure or two more, never fewer
        now = time.time()
        cache.set(self.key, [*self._recent(now), now][-self.limit :], self.window)


class ThrottledBasicAuthentication(BasicAuthentication):
    """DRF's HTTP Basic, its wrong passwords counted per client (module docstring)."""

    def authenticate_credentials(self, userid, password, request=None):
        failures = BasicAuthFailures(request)
        wait = failures.wait()
        if wait is not None:
            logger.warning(
                "HTTP Basic refused for %s for %s s: too many wrong passwords", failures.key, wait
            )
            raise Throttled(
                wait=wait, detail="Too many wrong passwords from this address; try again later."
            )
        try:
            return super().authenticate_credentials(userid, password, request)
        except AuthenticationFailed:
            failures.record()
            raise
