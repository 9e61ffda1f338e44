"""A client's wrong passwords, however they come (HTTP Basic, the login forms), counted in
Django's cache (Redis, shared by every web process) so that past ROCKRISK_LOGIN_FAILURE_RATE
its login attempts are refused before any password is hashed, the right one included, until
the window moves on. Each check of a password costs about 0.1-1 s of CPU with Django's
hashers; without a limit a client could also guess for ever.

When the cache cannot be reached the count is skipped and logged (fail open): an outage of
Redis must not lock every user out. Used by ``risk.api.basic_auth`` (answers 429 with
Retry-After) and ``rockrisk.logins`` (the admin's and ``/accounts/login/``'s forms answer
with a form error).
"""

from __future__ import annotations

import logging
import math
import time

from django.conf import settings
from django.core.cache import cache
from django.core.exceptions import ImproperlyConfigured
from redis.exceptions import RedisError
from rest_framework.throttling import BaseThrottle

__all__ = ["LoginFailures", "failure_rate"]

logger = logging.getLogger(__name__)

#: What an unreachable cache raises: the count is then skipped (fail open, logged), so that a
#: Redis outage does not lock everybody out of the admin and the API.
CACHE_ERRORS = (RedisError, OSError)

#: ROCKRISK_LOGIN_FAILURE_RATE's periods ("10/min"), in seconds.
PERIODS = {"s": 1, "sec": 1, "m": 60, "min": 60, "h": 3600, "hour": 3600, "d": 86400, "day": 86400}


def failure_rate() -> tuple[int, int]:
    """(failures, seconds) of ROCKRISK_LOGIN_FAILURE_RATE ("10/min": 10 per 60 s)."""
    text = settings.ROCKRISK_LOGIN_FAILURE_RATE
    count, _sep, period = str(text).partition("/")
    try:
        failures, seconds = int(count), PERIODS[period.strip().lower()]
    except (ValueError, KeyError):
        failures = seconds = 0
    if failures <= 0 or seconds <= 0:
        raise ImproperlyConfigured(
            f"ROCKRISK_LOGIN_FAILURE_RATE={text!r}: use failures per period, e.g. 10/min "
            f"(periods: s, min, hour, day)"
        )
    return failures, seconds


class LoginFailures:
    """The recent wrong passwords of one client (its address as DRF's throttles see it:
    REMOTE_ADDR, or X-Forwarded-For behind ``NUM_PROXIES`` proxies) in Django's cache."""

    def __init__(self, request):
        self.key = f"login-failures:{BaseThrottle().get_ident(request)}"
        self.limit, self.window = failure_rate()

    def _recent(self, now: float) -> list[float]:
        return [t for t in cache.get(self.key, []) if t > now - self.window]

    def wait(self) -> int | None:
        """Seconds until this client may try a password again; None when it may now (also
        when the cache cannot be reached: logged, the password is checked as without it)."""
        now = time.time()
        try:
            recent = self._recent(now)
        except CACHE_ERRORS as exc:
            logger.warning("login failures of %s not checked: no cache (%s)", self.key, exc)
            return None
        if len(recent) < self.limit:
            return None
        return max(1, math.ceil(recent[-self.limit] + self.window - now))

    def record(self) -> None:
        # read-modify-write: two processes at once may each miss the other's failure, which
        # lets a client a failure or two more, never fewer
        now = time.time()
        try:
            cache.set(self.key, [*self._recent(now), now][-self.limit :], self.window)
        except CACHE_ERRORS as exc:
            logger.warning("login failure of %s not counted: no cache (%s)", self.key, exc)
