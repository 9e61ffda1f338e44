"""The Content-Security-Policy header and the API docs page, through Django's test client.

The browser's side of the policy (nothing blocked that the pages need, injected script
refused) is in test_browser_security.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from django.core.exceptions import ImproperlyConfigured
from django.test import Client

from rockrisk.settings.content_security import content_security_policy, tile_origin
from tests.frontend.conftest import build_analysed_site

ROOT = Path(__file__).resolve().parents[2]


def directives(response) -> dict[str, list[str]]:
    header = response["Content-Security-Policy"]
    return {part.split()[0]: part.split()[1:] for part in header.split(";") if part.strip()}


@pytest.fixture
def engineer_client(users):
    client = Client()
    client.force_login(users["engineer"])
    return client


@pytest.mark.parametrize(
    ("url", "origin"),
    [
        ("https://tiles.example.org/{z}/{x}/{y}.png", "https://tiles.example.org"),
        ("https://{s}.tile.example.org/{z}/{x}/{y}.png", "https://*.tile.example.org"),
        ("http://127.0.0.1:8080/wmts/{z}/{y}/{x}.jpeg", "http://127.0.0.1:8080"),
    ],
)
def test_tile_origin_is_the_scheme_host_and_port(url, origin):
    assert tile_origin(url) == origin


@pytest.mark.parametrize(
    "url", ["/tiles/{z}/{x}/{y}.png", "ftp://tiles.example.org/{z}", "https://tiles.{s}.org/{z}"]
)
def test_tile_origin_refuses_what_csp_cannot_express(url):
    with pytest.raises(ImproperlyConfigured, match="ROCKRISK_TILE_URL"):
        tile_origin(url)


def test_policy_without_tiles_allows_only_the_app_itself():
    policy = content_security_policy()["DIRECTIVES"]
    assert policy["script-src"] == ["'self'"]
    assert policy["style-src"] == ["'self'"]
    assert policy["img-src"] == ["'self'", "data:"]
    assert policy["object-src"] == ["'none'"]
    assert policy["frame-ancestors"] == ["'none'"]
    assert not any("unsafe" in v for values in policy.values() for v in values)


def test_settings_read_the_tile_url_from_the_environment():
    """The real settings module, imported with ROCKRISK_TILE_URL set, in a fresh process."""
    env = dict(os.environ, ROCKRISK_TILE_URL="https://{s}.tile.example.org/{z}/{x}/{y}.png")
    env["DJANGO_SETTINGS_MODULE"] = "rockrisk.settings.test"
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import json; from django.conf import settings; "
            "print(json.dumps(settings.CONTENT_SECURITY_POLICY['DIRECTIVES']))",
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    policy = json.loads(out)
    assert policy["img-src"] == ["'self'", "data:", "https://*.tile.example.org"]
    assert policy["script-src"] == ["'self'"] and policy["connect-src"] == ["'self'"]


@pytest.mark.django_db
def test_every_page_has_the_header(client, engineer_client, media_root, tmp_path):
    site = build_analysed_site(tmp_path).site
    for response in (
        client.get("/accounts/login/"),
        engineer_client.get("/"),
        engineer_client.get(f"/sites/{site.pk}/"),
        engineer_client.get("/api/docs/"),
        engineer_client.get(f"/api/sites/{site.pk}/"),
    ):
        assert response.status_code == 200
        assert directives(response)["script-src"] == ["'self'"]
        assert "'unsafe-inline'" not in response["Content-Security-Policy"]


@pytest.mark.django_db
def test_only_the_admin_may_use_inline_styles(admin_client):
    policy = directives(admin_client.get("/admin/"))
    assert policy["style-src"] == ["'self'", "'unsafe-inline'"]
    assert policy["script-src"] == ["'self'"]


@pytest.mark.django_db
def test_pages_carry_no_inline_script(engineer_client, media_root, tmp_path):
    """Inline <script> (other than JSON data blocks) or handler attributes would be blocked."""
    import re

    site = build_analysed_site(tmp_path).site
    for url in ("/", f"/sites/{site.pk}/", "/api/docs/", "/accounts/login/"):
        html = engineer_client.get(url).content.decode()
        for tag in re.findall(r"<script\b[^>]*>", html):
            assert "src=" in tag or 'type="application/json"' in tag, (url, tag)
        assert not re.search(r"\son[a-z]+\s*=", html), url
        assert "<style" not in html, url


@pytest.mark.django_db
def test_api_docs_come_from_the_sidecar_package(engineer_client):
    html = engineer_client.get("/api/docs/").content.decode()
    assert "/static/drf_spectacular_sidecar/swagger-ui-dist/swagger-ui-bundle.js" in html
    assert "cdn" not in html.lower() and "https://" not in html
    script = engineer_client.get("/api/docs/?script=")
    assert script.status_code == 200
    assert script["Content-Type"].startswith("application/javascript")
    assert b"SwaggerUIBundle(" in script.content and b"/api/schema/" in script.content
    assert b'"validatorUrl": null' in script.content  # no badge from the public validator
