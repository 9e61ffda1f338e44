"""The login forms (the admin's and ``/accounts/login/``), their wrong passwords throttled per
client with HTTP Basic's (``risk.core.login_failures``): past ROCKRISK_LOGIN_FAILURE_RATE a
client's logins are refused with a form error that says when to try again, before any
password is checked."""

from __future__ import annotations

import logging

from django import forms
from django.contrib.admin.forms import AdminAuthenticationForm
from django.contrib.auth.forms import AuthenticationForm

from risk.core.login_failures import LoginFailures

__all__ = ["AdminLoginForm", "LoginForm"]

logger = logging.getLogger(__name__)


class ThrottledLogin:
    """A mixin for Django's authentication forms (before the form class in the bases)."""

    def clean(self):
        failures = LoginFailures(self.request)
        wait = failures.wait()
        if wait is not None:
            logger.warning(
                "login refused for %s for %s s: too many wrong passwords", failures.key, wait
            )
            raise forms.ValidationError(
                "Too many wrong passwords from this address; try again in %(wait)s s.",
                code="throttled",
                params={"wait": wait},
            )
        try:
            return super().clean()
        except forms.ValidationError as exc:
            if getattr(exc, "code", None) == "invalid_login":
                failures.record()
            raise


class LoginForm(ThrottledLogin, AuthenticationForm):
    """``/accounts/login/``."""


class AdminLoginForm(ThrottledLogin, AdminAuthenticationForm):
    """The admin's login (staff only, as Django's)."""
