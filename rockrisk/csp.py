"""django-csp's middleware with one documented exception: inline ``<style>`` in the admin.

Two admin pages of the risk app (the inventory preview and the magnitude-frequency fit) carry
a small ``<style>`` block in their templates. Scripts stay strict everywhere; only under the
admin's URL prefix does ``style-src`` also allow ``'unsafe-inline'``, until those blocks move
to a static stylesheet (then this class goes and settings name ``csp.middleware.CSPMiddleware``).
"""

from __future__ import annotations

from csp.constants import UNSAFE_INLINE
from csp.middleware import CSPMiddleware, PolicyParts

ADMIN_PREFIX = "/admin/"


class RockRiskCSPMiddleware(CSPMiddleware):
    def get_policy_parts(self, request, response, report_only: bool = False) -> PolicyParts:
        parts = super().get_policy_parts(request, response, report_only)
        if not report_only and request.path_info.startswith(ADMIN_PREFIX):
            update = dict(parts.update or {})
            update["style-src"] = [*update.get("style-src", []), UNSAFE_INLINE]
            parts.update = update
        return parts
