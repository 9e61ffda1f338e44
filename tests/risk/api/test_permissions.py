"""Who may do what: anonymous users nothing, engineers (logged in) read, admins (staff) write,
upload rasters and start analyses; CSRF on session writes."""

from __future__ import annotations

import json

import pytest
from django.test import Client
from django.urls import reverse

from risk.api.urls import router
from tests.risk import factories as f

pytestmark = pytest.mark.django_db


@pytest.fixture
def world(site):
    from risk.models import ScenarioRaster

    sections = f.thesis_site(site)
    f.SourceAreaFactory(site=site)
    fence = f.FenceFactory(site=site)
    analysis = f.done_analysis(site, sections)
    # a raster on the DEM's grid for the raster download (the DEM itself will do)
    ScenarioRaster.objects.create(
        scenario=analysis.scenarios.first(),
        kind="max_energy_kj",
        file=site.dem.name,
        min_value=0.0,
        max_value=1.0,
    )
    return {
        "site": site.pk,
        "section": sections[0].pk,
        "fence": fence.pk,
        "source": site.source_areas.first().pk,
        "analysis": analysis.pk,
        "scenario": analysis.scenarios.first().pk,
    }


#: Actions that only take POST (they start, estimate, cancel or resume work).
POST_ONLY = ("/analyse/", "/estimate/", "/cancel/", "/resume/")


def api_urls(world) -> list[str]:
    """Every route of the API router (list, detail and extra actions), filled with real ids."""
    urls = []
    for pattern in router.urls:
        text = str(pattern.pattern)
        if "format" in text:
            continue
        name = pattern.name
        kwargs = {"pk": world[name.split("-")[0]]} if "<pk>" in text or "(?P<pk>" in text else {}
        if "(?P<kind>" in text:
            kwargs["kind"] = "max_energy_kj"
        urls.append(reverse(name, kwargs=kwargs))
    return sorted(set(urls))


def test_the_route_list_covers_the_design(world):
    urls = api_urls(world)
    site = world["site"]
    for expected in (
        f"/api/sites/{site}/qra/",
        f"/api/sites/{site}/sections/",
        f"/api/sites/{site}/deposits/",
        f"/api/sites/{site}/analyse/",
        f"/api/sections/{world['section']}/qra/",
        f"/api/analyses/{world['analysis']}/",
    ):
        assert expected in urls
    assert len(urls) >= 20


def test_anonymous_users_get_nothing_from_the_api(world):
    client = Client()
    for url in api_urls(world):
        for method in ("get", "post"):
            response = getattr(client, method)(url)
            assert response.status_code in (401, 403), (method, url, response.status_code)
            assert "features" not in response.content.decode()


@pytest.mark.parametrize(
    "path",
    [
        "/admin/",
        "/admin/risk/site/",
        "/admin/risk/trailsection/",
        "/admin/risk/magnitudefrequencytable/add/",
    ],
)
def test_anonymous_and_engineers_are_sent_to_the_admin_login(path, engineer_client):
    for client in (Client(), engineer_client):
        response = client.get(path)
        assert response.status_code == 302
        assert response["Location"].startswith("/admin/login/")


def test_engineers_read_everything_but_write_nothing(
    world, engineer_client, broker_queue, django_capture_on_commit_callbacks
):
    for url in api_urls(world):
        if url.endswith(POST_ONLY):
            continue
        assert engineer_client.get(url).status_code == 200, url
    site = world["site"]
    with django_capture_on_commit_callbacks(execute=True):
        for url in [u for u in api_urls(world) if u.endswith(POST_ONLY)]:
            assert engineer_client.post(url).status_code == 403, url
    assert broker_queue.tasks() == []
    feature = {
        "type": "Feature",
        "geometry": json.loads(f.line((10, 20), (60, 20)).geojson),
        "properties": {"site": site, "name": "x", "visitors_per_day": 1},
    }
    for method, url in [
        ("post", "/api/sections/"),
        ("post", "/api/fences/"),
        ("put", f"/api/sections/{world['section']}/"),
        ("patch", f"/api/fences/{world['fence']}/"),
        ("delete", f"/api/sources/{world['source']}/"),
    ]:
        response = getattr(engineer_client, method)(url, feature, content_type="application/json")
        assert response.status_code == 403, (method, url)


def test_admins_write_and_start_analyses(
    world, admin_client, broker_queue, django_capture_on_commit_callbacks
):
    with django_capture_on_commit_callbacks(execute=True):
        response = admin_client.post(f"/api/sites/{world['site']}/analyse/")
    assert response.status_code == 202
    sent = broker_queue.args("risk.run_chunk")
    assert sent and sorted(sent) == f.sent_chunk_ids(response.json()["analysis_id"])
    patch = admin_client.patch(
        f"/api/fences/{world['fence']}/",
        {"properties": {"height_m": 5}},
        content_type="application/json",
    )
    assert patch.status_code == 200 and patch.json()["properties"]["height_m"] == 5
    assert admin_client.delete(f"/api/sources/{world['source']}/").status_code == 204


def test_csrf_is_enforced_for_session_writes(world, admin_user, broker_queue):
    client = Client(enforce_csrf_checks=True)
    client.force_login(admin_user)
    url = f"/api/sites/{world['site']}/analyse/"
    refused = client.post(url)
    assert refused.status_code == 403 and "CSRF" in refused.content.decode()
    client.get("/admin/")  # sets the csrftoken cookie
    token = client.cookies["csrftoken"].value
    accepted = client.post(url, HTTP_X_CSRFTOKEN=token)
    assert accepted.status_code == 202, accepted.content
