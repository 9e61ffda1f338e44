"""The REST API: routes and JSON shapes of docs/risk-design.md, GeoJSON in EPSG:4326, query
counts that do not grow with the number of sites or sections."""

from __future__ import annotations

import json

import pytest
from django.contrib.gis.geos import Point
from django.test import Client

from risk.models import Analysis, Deposit, TrailSection
from tests.risk import factories as f

pytestmark = pytest.mark.django_db


def _count_queries(client, url, django_assert_num_queries):
    from django.db import connection
    from django.test.utils import CaptureQueriesContext

    with CaptureQueriesContext(connection) as ctx:
        assert client.get(url).status_code == 200
    return len(ctx.captured_queries)


def test_site_list_shows_the_last_analysis_and_its_progress(
    engineer_client, site, django_assert_num_queries
):
    f.SourceAreaFactory(site=site)
    f.thesis_site(site)
    analysis = f.done_analysis(site, list(site.trail_sections.all()))
    body = engineer_client.get("/api/sites/").json()
    assert body == [
        {
            "id": site.pk,
            "name": site.name,
            "slug": site.slug,
            "srid": 2056,
            "is_synthetic": False,
            "stale": site.stale,
            "last_analysis": {
                "id": analysis.pk,
                "status": "done",
                "finished": body[0]["last_analysis"]["finished"],
                "progress": {
                    "chunks_done": 0,
                    "chunks_total": 0,
                    "releases_done": 0,
                    "releases_total": 0,
                    "fraction": 1.0,  # done
                    "eta_s": None,
                },
            },
        }
    ]
    few = _count_queries(engineer_client, "/api/sites/", django_assert_num_queries)
    for _ in range(4):
        other = f.SiteFactory()
        Analysis.objects.create(site=other)
    many = _count_queries(engineer_client, "/api/sites/", django_assert_num_queries)
    assert few == many
    with django_assert_num_queries(many):
        engineer_client.get("/api/sites/")


def test_site_detail_has_bounds_in_wgs84(engineer_client, site):
    body = engineer_client.get(f"/api/sites/{site.pk}/").json()
    (south, west), (north, east) = body["bounds_wgs84"]
    assert 46.9 < south < north < 47.0 and 7.4 < west < east < 7.5  # Bern
    assert body["bounds"] == [f.X0, f.Y0 - 100, f.X0 + 120, f.Y0]
    assert body["cell_size"] == 2.0 and body["width"] == 60 and body["last_analysis"] is None


@pytest.mark.parametrize(
    ("route", "factory", "props"),
    [
        (
            "sections",
            f.TrailSectionFactory,
            {"visitors_per_day", "person_width_m", "walking_speed_kmh", "length_m"},
        ),
        ("fences", f.FenceFactory, {"height_m", "capacity_kj", "length_m"}),
        ("sources", f.SourceAreaFactory, {"weight", "area_m2"}),
    ],
)
def test_features_are_geojson_in_wgs84_with_constant_queries(
    engineer_client, site, route, factory, props, django_assert_num_queries
):
    factory(site=site)
    factory()  # another site's: not listed
    url = f"/api/sites/{site.pk}/{route}/"
    body = engineer_client.get(url).json()
    assert body["type"] == "FeatureCollection" and len(body["features"]) == 1
    feature = body["features"][0]
    lon, lat = (
        feature["geometry"]["coordinates"][0]
        if route != "sources"
        else feature["geometry"]["coordinates"][0][0]
    )
    assert 7.4 < lon < 7.5 and 46.9 < lat < 47.0
    assert {"id", "name", "site"} | props <= set(feature["properties"])
    few = _count_queries(engineer_client, url, django_assert_num_queries)
    for _ in range(15):
        factory(site=site)
    with django_assert_num_queries(few):
        assert len(engineer_client.get(url).json()["features"]) == 16


def test_site_risk_endpoint_shape_and_constant_queries(
    engineer_client, site, django_assert_num_queries
):
    sections = f.thesis_site(site, n_sections=2)
    f.done_analysis(site, sections)
    url = f"/api/sites/{site.pk}/qra/?fragmentation=0&fences=0"
    body = engineer_client.get(url).json()
    assert body["configuration"] == {"fragmentation": False, "fences": False}
    assert len(body["sections"]) == 2
    section = body["sections"][0]
    assert float(f"{section['total_risk']:.2g}") == 0.012
    assert {"section_id", "name", "total_risk", "ci_low", "ci_high", "classes"} <= set(section)
    # the PLL and the individual risk of one person beside it, and the laws behind them
    assert {"expected_fatalities", "individual_risk"} <= set(section)
    assert 0 < section["individual_risk"] < section["total_risk"]
    assert body["exposure"]["exposure_cap"] == "thesis"  # the thesis site: table 5.4
    assert set(section["classes"][0]) >= {
        "volume_class",
        "label",
        "annual_frequency",
        "vulnerability",
        "reach_probability",
        "exposure",
        "risk",
        "ci_low",
        "ci_high",
        "distribution",
        "widths",
    }
    assert body["total_risk"] == pytest.approx(sum(s["total_risk"] for s in body["sections"]))
    few = _count_queries(engineer_client, url, django_assert_num_queries)
    more = [
        f.TrailSectionFactory(site=site, name=f"extra {i}", visitors_per_day=100) for i in range(8)
    ]
    f.done_analysis(site, sections + more)
    with django_assert_num_queries(few):
        assert len(engineer_client.get(url).json()["sections"]) == 10
    assert engineer_client.get(f"/api/sites/{site.pk}/qra/?fences=maybe").status_code == 400


def test_section_risk_endpoint_has_all_configurations(engineer_client, site):
    (section,) = f.thesis_site(site)
    f.done_analysis(site, [section])
    body = engineer_client.get(f"/api/sections/{section.pk}/qra/").json()
    assert len(body["configurations"]) == 4
    assert set(body["fence_reduction"]) == {"unfragmented", "fragmental"}


def test_fence_reduction_endpoint(engineer_client, site):
    sections = f.thesis_site(site)
    f.done_analysis(site, sections)
    body = engineer_client.get(f"/api/sites/{site.pk}/fence-reduction/?fragmentation=0").json()
    assert body["total"]["relative"] == pytest.approx(0.8, abs=0.03)


def test_analyse_starts_an_analysis_and_enqueues_it(
    admin_client, site_with_classes, broker_queue, django_capture_on_commit_callbacks
):
    f.SourceAreaFactory(site=site_with_classes)
    with django_capture_on_commit_callbacks(execute=True):
        response = admin_client.post(f"/api/sites/{site_with_classes.pk}/analyse/")
    assert response.status_code == 202, response.content
    body = response.json()
    assert body["status"] == "running"  # the answer agrees with the next poll
    assert sorted(broker_queue.args("risk.run_chunk")) == f.sent_chunk_ids(body["analysis_id"])
    # round 0 of each scenario: the factory site's 30 releases, in chunks of whole batches
    # sized by the pilot's cost (here one chunk each: the scenarios are cheap)
    assert body["scenarios"] == 24 and body["chunks"] >= 24 and body["reused"] == 0
    assert body["estimate"]["compute_s"] > 0 and "estimated" in body["estimate"]["message"]
    progress = admin_client.get(f"/api/analyses/{body['analysis_id']}/").json()
    assert progress["status"] == "running"  # handed to the workers
    chunks = body["chunks"]
    assert progress["progress"]["chunks_total"] == chunks
    assert progress["progress"]["chunks_done"] == 0
    assert progress["progress"]["releases_total"] == 24 * 30
    assert progress["progress"]["fraction"] == 0.0 and progress["progress"]["eta_s"] > 0
    assert progress["queue"] == {"in_flight": 8, "waiting": chunks - 8, "behind": 0}
    scenarios = admin_client.get(f"/api/sites/{site_with_classes.pk}/scenarios/").json()
    assert len(scenarios) == 24 and scenarios[0]["tracking"] == "bounded"
    assert sum(s["progress"]["chunks_total"] for s in scenarios) == chunks
    again = admin_client.post(f"/api/sites/{site_with_classes.pk}/analyse/")
    assert again.status_code == 400 and "still running" in again.content.decode()
    listed = admin_client.get(f"/api/scenarios/?analysis={body['analysis_id']}").json()
    assert len(listed) == 24


def test_analyse_refuses_a_class_too_large_to_fragment_with_a_400(admin_client, site):
    from risk.sites import services

    services.volume_classes_replace(
        site=site,
        classes=[{"label": "rock avalanche <b>", "lower_m3": 5e6, "upper_m3": None,
                  "representative_volumes": [1e7]}],
    )
    f.SourceAreaFactory(site=site)
    response = admin_client.post(f"/api/sites/{site.pk}/analyse/", {"confirm": True},
                                 content_type="application/json")
    assert response.status_code == 400, response.content
    assert "min_fragment_volume to at least" in response.content.decode()
    assert not site.analyses.exists()


def test_deposits_are_geojson_points(engineer_client, site):
    sections = f.thesis_site(site)
    analysis = f.done_analysis(site, sections)
    scenario = analysis.scenarios.get(fragmentation=True, fences=False, volume_class__label=">500")
    from risk.models import Chunk

    chunk = Chunk.objects.create(
        scenario=scenario, index=0, release_start=0, n_releases=10, status="done"
    )
    Deposit.objects.create(
        scenario=scenario,
        chunk=chunk,
        geom=f.point(50, 30),
        volume_m3=2.5,
        release=3,
        generation=1,
        status=0,
        runout_m=70.0,
    )
    url = f"/api/sites/{site.pk}/deposits/?fragmentation=1&fences=0"
    body = engineer_client.get(url).json()
    assert body["type"] == "FeatureCollection" and len(body["features"]) == 1
    props = body["features"][0]["properties"]
    assert props["volume_m3"] == 2.5 and props["volume_class"] == scenario.volume_class_id
    other_class = site.volume_classes.get(label="<=0.05").pk
    assert engineer_client.get(url + f"&volume_class={other_class}").json()["features"] == []


def test_admins_create_sections_from_geojson_in_any_crs(admin_client, site):
    geometry = json.loads(f.line((10, 20), (110, 22)).transform(4326, clone=True).geojson)
    feature = {
        "type": "Feature",
        "geometry": geometry,
        "properties": {"site": site.pk, "name": "new", "visitors_per_day": 300},
    }
    response = admin_client.post("/api/sections/", feature, content_type="application/json")
    assert response.status_code == 201, response.content
    stored = TrailSection.objects.get(name="new")
    assert stored.geom.srid == 2056
    assert stored.geom.coords[0] == pytest.approx((f.X0 + 10, f.Y0 - 80), abs=0.01)
    far = {
        **feature,
        "geometry": {"type": "LineString", "coordinates": [[8.0, 47.0], [8.001, 47.0]]},
    }
    far["properties"] = {**feature["properties"], "name": "far"}
    response = admin_client.post("/api/sections/", far, content_type="application/json")
    assert response.status_code == 400
    assert "not inside the DEM extent" in response.json()["geom"][0]
    patch = admin_client.patch(
        f"/api/sections/{stored.pk}/",
        {"properties": {"walking_speed_kmh": 0}},
        content_type="application/json",
    )
    assert patch.status_code == 400 and "km/h" in patch.content.decode()
    assert admin_client.delete(f"/api/sections/{stored.pk}/").status_code == 204


def test_filters_by_site(engineer_client, site):
    f.FenceFactory(site=site)
    f.FenceFactory()
    assert len(engineer_client.get(f"/api/fences/?site={site.pk}").json()["features"]) == 1
    assert len(engineer_client.get("/api/fences/").json()["features"]) == 2
    assert engineer_client.get("/api/fences/?site=x").status_code == 400


def test_openapi_schema_builds(engineer_client):
    response = engineer_client.get("/api/schema/")
    assert response.status_code == 200
    text = response.content.decode()
    for path in (
        "/api/sites/{id}/qra/",
        "/api/sections/{id}/qra/",
        "/api/sites/{id}/analyse/",
        "/api/sites/{id}/deposits/",
        "/api/analyses/{id}/",
    ):
        assert path in text


def test_schema_generation_has_no_warnings():
    from django.core.management import call_command

    call_command("spectacular", "--validate", "--fail-on-warn", "--file", "/dev/null")


_ = (Client, Point)


def test_maps_of_a_compromise_scenario_are_flagged(engineer_client, site):
    # a non-proportional allocation draws the source cells in unequal shares: the risk is
    # reweighted, the rasters and deposit points are not (ADR 0017), so the API says so
    from risk.analyses.allocation import MIXTURE_NOTE
    from risk.models import Chunk

    sections = f.thesis_site(site)
    analysis = f.done_analysis(site, sections)
    scenario = analysis.scenarios.get(fragmentation=True, fences=False, volume_class__label=">500")
    scenario.parameters = {**(scenario.parameters or {}), "release_allocation": "compromise"}
    scenario.save(update_fields=["parameters"])
    chunk = Chunk.objects.create(
        scenario=scenario, index=0, release_start=0, n_releases=10, status="done"
    )
    Deposit.objects.create(
        scenario=scenario, chunk=chunk, geom=f.point(50, 30), volume_m3=2.5, release=3,
        generation=1, status=0, runout_m=70.0,
    )
    listed = engineer_client.get(f"/api/scenarios/?analysis={analysis.pk}").json()
    by_id = {s["id"]: s for s in listed}
    assert by_id[scenario.pk]["release_allocation"] == "compromise"
    assert by_id[scenario.pk]["maps_note"] == MIXTURE_NOTE
    others = [s for s in listed if s["id"] != scenario.pk]
    assert others and all(s["maps_note"] == "" for s in others)
    assert all(s["release_allocation"] == "proportional" for s in others)
    url = f"/api/sites/{site.pk}/deposits/?fragmentation=1&fences=0"
    body = engineer_client.get(url).json()
    assert body["maps_note"].startswith(MIXTURE_NOTE) and ">500" in body["maps_note"]
    other_class = site.volume_classes.get(label="<=0.05").pk
    assert engineer_client.get(url + f"&volume_class={other_class}").json()["maps_note"] == ""
    unflagged = f"/api/sites/{site.pk}/deposits/?fragmentation=0&fences=0"
    assert engineer_client.get(unflagged).json()["maps_note"] == ""
    statistics = engineer_client.get(
        f"/api/sites/{site.pk}/deposit-statistics/?fragmentation=1&fences=0"
    ).json()
    assert statistics["maps_note"].startswith(MIXTURE_NOTE)
