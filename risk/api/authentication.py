"""401 with a challenge, not 403, when a request to the API has no or wrong credentials.

DRF answers 401 only when the *first* authentication class of a view names a
``WWW-Authenticate`` challenge; the first one here is the session (the map's own requests),
which has none, so a script without credentials, or with a wrong password, got 403. The views
of the API take the first challenge of any of their authentication classes instead (HTTP Basic:
``Basic realm="api"``; a token scheme added later challenges the same way).
"""

from __future__ import annotations

from drf_spectacular.authentication import BasicScheme
from rest_framework.routers import APIRootView


class ChallengeMixin:
    """For DRF views: the first ``WWW-Authenticate`` challenge of any authenticator."""

    def get_authenticate_header(self, request):
        for authenticator in request.authenticators:
            header = authenticator.authenticate_header(request)
            if header:
                return header
        return None


class ApiRootView(ChallengeMixin, APIRootView):
    """The router's index of the API (``GET /api/``), with the same challenge."""


class ThrottledBasicScheme(BasicScheme):
    """The schema's "basicAuth" for the throttled HTTP Basic (risk.api.basic_auth), which
    drf-spectacular does not recognise as a subclass of DRF's."""

    target_class = "risk.api.basic_auth.ThrottledBasicAuthentication"
