"""The Content-Security-Policy of every page (django-csp), built from the settings.

No inline script anywhere (the pages pass their data through ``json_script`` and load only
static files), nothing from another host: the one exception is the optional base-map tile
server (``ROCKRISK_TILE_URL``), whose origin is added to ``img-src`` and nowhere else.
"""

from __future__ import annotations

import re
from urllib.parse import urlsplit

from django.core.exceptions import ImproperlyConfigured

SELF = "'self'"
NONE = "'none'"

_PLACEHOLDER = re.compile(r"\{[^}]*\}")


def tile_origin(url: str) -> str:
    """The CSP source of a Leaflet tile URL template: its scheme, host and port.

    A placeholder in the host's first label (``https://{s}.tile.example.org/{z}/{x}/{y}.png``)
    becomes CSP's wildcard (``https://*.tile.example.org``); a placeholder anywhere else in the
    host cannot be expressed in CSP and is refused.
    """
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise ImproperlyConfigured(
            f"ROCKRISK_TILE_URL must be an absolute http(s) URL template, got {url!r}"
        )
    host = parts.netloc.rsplit("@", 1)[-1]
    labels = host.split(".")
    if _PLACEHOLDER.fullmatch(labels[0] or "") and len(labels) > 2:
        labels[0] = "*"
    host = ".".join(labels)
    if _PLACEHOLDER.search(host) or not re.fullmatch(r"[\w*.:\[\]-]+", host):
        raise ImproperlyConfigured(
            f"ROCKRISK_TILE_URL: only the host's first label may be a placeholder ({url!r})"
        )
    return f"{parts.scheme}://{host}"


def content_security_policy(*, tile_url: str = "") -> dict:
    """django-csp's ``CONTENT_SECURITY_POLICY`` setting.

    ``img-src`` allows ``data:`` for the page's empty favicon and the icons that Swagger UI's
    stylesheet inlines; the map's own images (hillshade, rasters) come from ``'self'``.
    """
    img_src = [SELF, "data:"]
    if tile_url:
        img_src.append(tile_origin(tile_url))
    return {
        "DIRECTIVES": {
            "default-src": [SELF],
            "script-src": [SELF],
            "style-src": [SELF],
            "img-src": img_src,
            "font-src": [SELF],
            "connect-src": [SELF],
            "object-src": [NONE],
            "base-uri": [SELF],
            "form-action": [SELF],
            "frame-ancestors": [NONE],
        }
    }
