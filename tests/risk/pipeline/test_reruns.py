"""Staleness, input fingerprints and re-runs (risk.reruns), without workers.

The chunks a re-run sends are published to the real Redis broker on a queue of the test's own
(``broker_queue``), which no worker consumes, and read back; the end-to-end re-runs on real
workers are in tests/pipeline/test_scheduled_reruns.py.
"""

from __future__ import annotations

import os
import threading

import pytest
from django.db import connection
from django.utils import timezone

from risk.analyses import services as analysis_services
from risk.analyses.fingerprints import vulnerability_version
from risk.core.status import Status
from risk.models import (
    Analysis,
    Chunk,
    RiskSnapshot,
    Scenario,
    Site,
)
from risk.pipeline import reruns
from risk.sites import services
from tests.risk import factories as f

CLASSES = [
    {"label": "small", "lower_m3": 0.1, "upper_m3": 1.0, "representative_volumes": [0.5]},
    {"label": "large", "lower_m3": 1.0, "upper_m3": 10.0, "representative_volumes": [3.0, 1.0]},
]


@pytest.fixture
def sent(broker_queue):
    """``sent()``: the chunk ids published to the real broker so far (after commit), read back
    from the test's own queue, which no worker consumes."""
    return lambda: broker_queue.args("risk.run_chunk")


def build(site):
    services.source_area_create(site=site, name="cliff", geom=f.box(40, 80, 80, 95))
    services.trail_section_create(
        site=site, name="trail", geom=f.line((10, 20), (110, 22)), visitors_per_day=100.0
    )
    services.fence_create(
        site=site, name="fence", geom=f.line((20, 50), (100, 50)), height_m=3.0, capacity_kj=500.0
    )
    services.volume_classes_replace(site=site, classes=CLASSES)
    services.mf_table_create(site=site, frequencies={"small": 0.5, "large": 0.05}, activate=True)
    return site


@pytest.fixture
def built(site):
    return build(site)


def fingerprints(site) -> dict[tuple[str, bool, bool], str]:
    return {
        (s.volume_class.label, s.fragmentation, s.fences): s.input_fingerprint
        for s in analysis_services.scenario_matrix(site=Site.objects.get(pk=site.pk))
    }


def changed(before: dict, after: dict) -> set:
    assert before.keys() == after.keys()
    return {key for key in before if before[key] != after[key]}


ALL = {
    (c["label"], frag, fences)
    for c in CLASSES
    for frag in (False, True)
    for fences in (False, True)
}
FENCED = {key for key in ALL if key[2]}


def finish(analysis: Analysis) -> Analysis:
    """Mark an analysis done as if the workers had run it (no results needed here)."""
    now = timezone.now()
    Chunk.objects.filter(scenario__analysis=analysis).update(status=Status.DONE, attempts=1)
    for scenario in analysis.scenarios.all():
        Scenario.objects.filter(pk=scenario.pk).update(
            status=Status.DONE, chunks_done=scenario.chunks_total, finished=now
        )
    Analysis.objects.filter(pk=analysis.pk).update(status=Status.DONE, finished=now)
    analysis.refresh_from_db()
    return analysis


# --- fingerprints ---------------------------------------------------------------------------------


def test_fingerprints_are_stable_and_distinct_per_scenario(built):
    first = fingerprints(built)
    assert first.keys() == ALL
    assert fingerprints(built) == first
    assert len(set(first.values())) == len(ALL)
    assert all(len(v) == 64 for v in first.values())


@pytest.mark.parametrize(
    "change, expected",
    [
        (
            lambda s: services.site_feature_update(instance=s.fences.get(), capacity_kj=800.0),
            FENCED,
        ),
        (lambda s: services.site_feature_update(instance=s.fences.get(), height_m=4.0), FENCED),
        (
            lambda s: services.site_feature_update(
                instance=s.fences.get(), geom=f.line((20, 55), (100, 55))
            ),
            FENCED,
        ),
        (lambda s: services.site_feature_delete(instance=s.fences.get()), FENCED),
        (
            lambda s: services.site_feature_update(
                instance=s.source_areas.get(), geom=f.box(40, 82, 80, 95)
            ),
            ALL,
        ),
        (lambda s: services.site_feature_update(instance=s.source_areas.get(), weight=2.0), ALL),
        (
            lambda s: services.site_feature_update(
                instance=s.trail_sections.get(), geom=f.line((10, 25), (110, 25))
            ),
            ALL,
        ),
        (
            lambda s: services.trail_section_create(
                site=s, name="new", geom=f.line((10, 30), (110, 30)), visitors_per_day=5.0
            ),
            ALL,
        ),
        (
            lambda s: services.volume_classes_replace(
                site=s,
                classes=[CLASSES[0], {**CLASSES[1], "representative_volumes": [2.0, 2.0]}],
            ),
            {key for key in ALL if key[0] == "large"},
        ),
        (lambda s: services.site_update(site=s, parameters={**s.parameters, "dt": 0.004}), ALL),
        (
            lambda s: services.site_update(site=s, parameters={**s.parameters, "n_releases": 40}),
            ALL,
        ),
        (lambda s: services.site_update(site=s, parameters={**s.parameters, "chunk_size": 5}), ALL),
        (lambda s: services.site_update(site=s, parameters={**s.parameters, "seed": 3}), ALL),
        # risk-only inputs: the simulation does not change
        (
            lambda s: services.mf_table_create(
                site=s, frequencies={"small": 1.0, "large": 0.1}, activate=True
            ),
            set(),
        ),
        (
            lambda s: services.vulnerability_set(
                volume_class=s.volume_classes.get(label="small"), value=0.3
            ),
            set(),
        ),
        (
            lambda s: services.site_feature_update(
                instance=s.trail_sections.get(), visitors_per_day=900.0
            ),
            set(),
        ),
        (lambda s: services.site_update(site=s, description="new words"), set()),
    ],
    ids=[
        "fence capacity",
        "fence height",
        "fence geometry",
        "fence deleted",
        "source geometry",
        "source weight",
        "section geometry",
        "section added",
        "class volumes",
        "parameter dt",
        "n_releases",
        "chunk_size",
        "seed",
        "mf table",
        "vulnerability",
        "section exposure",
        "description",
    ],
)
def test_a_fingerprint_changes_exactly_when_its_simulation_inputs_change(built, change, expected):
    before = fingerprints(built)
    change(Site.objects.get(pk=built.pk))
    assert changed(before, fingerprints(built)) == expected


def test_the_dem_and_land_cover_files_are_part_of_every_fingerprint(built, tmp_path):
    before = fingerprints(built)
    landcover = f.write_geotiff(
        tmp_path / "lc.tif", dtype="uint8", nodata=255, data=f.dem_array().astype("uint8") % 3
    )
    services.site_landcover_set(site=Site.objects.get(pk=built.pk), landcover_path=landcover)
    with_landcover = fingerprints(built)
    assert changed(before, with_landcover) == ALL
    assert Site.objects.get(pk=built.pk).stale_reasons[-1]["reason"] == "land cover replaced"

    dem = Site.objects.get(pk=built.pk).dem.path
    f.write_geotiff(dem, data=f.dem_array() + 1.0)
    stat = os.stat(dem)
    os.utime(dem, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert changed(with_landcover, fingerprints(built)) == ALL


def test_vulnerability_version_follows_the_rows(built):
    small = built.volume_classes.get(label="small")
    v0 = vulnerability_version(site=built)
    services.vulnerability_set(volume_class=small, value=0.4)
    v1 = vulnerability_version(site=built)
    services.vulnerability_set(volume_class=small, value=0.4)
    assert vulnerability_version(site=built) == v1 != v0
    services.vulnerability_set(volume_class=small, value=0.4, fragments_min=1, fragments_max=3)
    assert vulnerability_version(site=built) != v1


# --- staleness ------------------------------------------------------------------------------------


def test_changes_mark_the_site_stale_with_reasons_and_a_request_clears_them(built):
    analysis_services.analysis_request(site=built)
    site = Site.objects.get(pk=built.pk)
    assert not site.stale and site.stale_reasons == []

    table = services.mf_table_create(site=site, frequencies={"small": 1, "large": 0.1})
    assert not Site.objects.get(pk=site.pk).stale  # created, not active: nothing changed yet
    services.site_feature_update(instance=site.fences.get(), capacity_kj=900.0)
    services.mf_table_activate(table=table)
    services.vulnerability_set(volume_class=site.volume_classes.get(label="large"), value=0.7)
    services.site_mark_stale(site, "inventory 3 accepted")  # the inventory's entry point
    site.refresh_from_db()
    assert site.stale
    reasons = [r["reason"] for r in site.stale_reasons]
    assert reasons == [
        "fence 'fence' changed (capacity_kj)",
        "magnitude-frequency table v2 activated",
        "vulnerability of 'large' (f >= 1) set to 0.7",
        "inventory 3 accepted",
    ]
    assert all("at" in r for r in site.stale_reasons)

    Analysis.objects.update(status=Status.DONE)
    analysis = analysis_services.analysis_request(site=site)
    assert [r["reason"] for r in analysis.reasons] == reasons
    assert analysis.mf_table.version == 2
    assert analysis.vulnerability_version == vulnerability_version(site=site)
    site.refresh_from_db()
    assert not site.stale and site.stale_reasons == []


def test_site_save_keeps_the_stale_reasons(built):
    site = Site.objects.get(pk=built.pk)  # a copy loaded before the change
    services.site_mark_stale(built, "something")
    services.site_update(site=site, name="renamed")
    site.refresh_from_db()
    assert site.name == "renamed" and site.stale
    assert site.stale_reasons[-1]["reason"] == "something"


# --- re-runs --------------------------------------------------------------------------------------


def test_a_rerun_reuses_the_unchanged_scenarios_and_sends_only_the_changed_chunks(
    built, sent, django_capture_on_commit_callbacks
):
    first = finish(analysis_services.analysis_request(site=built))
    services.site_feature_update(instance=built.fences.get(), capacity_kj=100.0)

    with django_capture_on_commit_callbacks(execute=True):
        outcome = reruns.site_rerun(site=built)
    assert outcome.action == "analysis"
    assert (outcome.reused, outcome.simulated) == (4, 4)
    analysis = Analysis.objects.get(pk=outcome.analysis_id)
    assert analysis.trigger == "scheduled" and analysis.status == Status.RUNNING
    n_releases = built.parameters["n_releases"]
    for scenario in analysis.scenarios.all():
        chunks = list(scenario.chunks.order_by("release_start"))
        if scenario.fences:
            # simulated: round 0 covers every release (fewer than the stop rule's first
            # round), in whole batches sized by the pilot's cost
            assert scenario.reused_from is None and scenario.status == Status.QUEUED
            assert chunks and chunks[0].release_start == 0
            assert sum(c.n_releases for c in chunks) == n_releases
            assert all(c.n_releases % built.parameters["chunk_size"] == 0 for c in chunks[:-1])
            assert scenario.cost_per_release_s > 0  # the pilot's
        else:
            source = first.scenarios.get(
                volume_class=scenario.volume_class,
                fragmentation=scenario.fragmentation,
                fences=False,
            )
            assert scenario.reused_from == source
            assert scenario.input_fingerprint == source.input_fingerprint
            assert scenario.status == Status.DONE and chunks == []  # nothing to run
    # what was sent after commit: chunks of the fenced scenarios only, the in-flight limit
    fenced = Chunk.objects.filter(scenario__analysis=analysis, scenario__fences=True)
    assert outcome.chunks_sent == fenced.count()
    published = sorted(sent())
    assert published and published == f.sent_chunk_ids(analysis.pk)
    assert set(published) <= set(fenced.values_list("id", flat=True))
    assert not Site.objects.get(pk=built.pk).stale


def test_a_second_rerun_while_one_runs_does_nothing(built, sent):
    finish(analysis_services.analysis_request(site=built))
    services.site_feature_update(instance=built.fences.get(), capacity_kj=100.0)
    first = reruns.site_rerun(site=built)
    services.site_mark_stale(built, "changed again while running")
    second = reruns.site_rerun(site=built)
    assert (first.action, second.action) == ("analysis", "busy")
    assert built.analyses.count() == 2
    assert Site.objects.get(pk=built.pk).stale  # picked up by a later tick


@pytest.mark.django_db(transaction=True)
def test_two_concurrent_reruns_start_one_analysis(sent, media_root):
    site = build(f.SiteFactory())
    finish(analysis_services.analysis_request(site=site))
    services.site_feature_update(instance=site.fences.get(), capacity_kj=100.0)
    barrier = threading.Barrier(2)
    outcomes: list[str] = []

    def tick():
        try:
            barrier.wait()
            outcomes.append(reruns.site_rerun(site=Site.objects.get(pk=site.pk)).action)
        finally:
            connection.close()

    threads = [threading.Thread(target=tick) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    assert sorted(outcomes) == ["analysis", "busy"]
    assert site.analyses.count() == 2


def test_an_mf_change_only_recomputes_the_risk(built, sent, django_capture_on_commit_callbacks):
    finish(analysis_services.analysis_request(site=built))
    chunks = Chunk.objects.count()
    services.mf_table_create(site=built, frequencies={"small": 2.0, "large": 0.2}, activate=True)
    with django_capture_on_commit_callbacks(execute=True):
        outcome = reruns.site_rerun(site=built)
    assert outcome.action == "risk_only" and outcome.snapshots == 4  # 1 section x 4 configurations
    assert built.analyses.count() == 1 and Chunk.objects.count() == chunks and sent() == []
    assert not Site.objects.get(pk=built.pk).stale
    snapshot = RiskSnapshot.objects.get(
        section=built.trail_sections.get(), fragmentation=True, fences=False
    )
    assert snapshot.mf_table_version == 2
    assert snapshot.reason == "magnitude-frequency table v2 activated"
    # not stale any more: a second tick does nothing; forced, it writes nothing new
    assert reruns.site_rerun(site=built).action == "fresh"
    assert reruns.site_rerun(site=built, force=True).snapshots == 0


def test_an_exposure_change_marks_stale_and_only_recomputes_the_risk(
    built, sent, django_capture_on_commit_callbacks
):
    finish(analysis_services.analysis_request(site=built))
    section = built.trail_sections.get()
    services.site_feature_update(instance=section, name="trail, renamed")
    assert not Site.objects.get(pk=built.pk).stale  # a name is not an input
    services.site_feature_update(instance=section, visitors_per_day=250.0)
    site = Site.objects.get(pk=built.pk)
    assert site.stale and "visitors_per_day" in site.stale_reasons[-1]["reason"]
    with django_capture_on_commit_callbacks(execute=True):
        outcome = reruns.site_rerun(site=built)
    assert outcome.action == "risk_only" and outcome.snapshots == 4 and sent() == []
    assert built.analyses.count() == 1
    snapshot = RiskSnapshot.objects.get(section=section, fragmentation=True, fences=False)
    assert "visitors_per_day" in snapshot.reason


def test_the_periodic_task_reruns_stale_analysed_sites_only(built, sent):
    from risk.tasks import rerun_stale_sites

    never_analysed = build(f.SiteFactory())
    services.site_mark_stale(never_analysed, "new")
    broken = f.SiteFactory(stale=True)
    Analysis.objects.create(site=broken, status=Status.DONE)  # no classes any more
    finish(analysis_services.analysis_request(site=built))
    services.site_feature_update(instance=built.fences.get(), capacity_kj=100.0)

    outcomes = rerun_stale_sites.apply().get()
    assert set(outcomes) == {str(built.pk), str(broken.pk)}
    assert outcomes[str(built.pk)]["action"] == "analysis"
    assert outcomes[str(broken.pk)]["action"] == "error"
    assert never_analysed.analyses.count() == 0
    again = rerun_stale_sites.apply().get()  # idempotent: the re-run is still running
    assert again[str(broken.pk)]["action"] == "error" and str(built.pk) not in again


def test_the_beat_schedule_is_installed_by_the_database_scheduler(transactional_db, settings):
    from django_celery_beat.models import PeriodicTask
    from django_celery_beat.schedulers import DatabaseScheduler

    from rockrisk.celery import app

    entry = settings.CELERY_BEAT_SCHEDULE["rerun-stale-sites"]
    assert entry["task"] == "risk.rerun_stale_sites" and entry["schedule"] == 600.0
    assert "risk.rerun_stale_sites" in app.tasks
    DatabaseScheduler(app=app)
    task = PeriodicTask.objects.get(name="rerun-stale-sites")
    assert task.task == "risk.rerun_stale_sites" and task.enabled
    assert (task.interval.every, task.interval.period) == (600, "seconds")


def test_the_qra_names_the_versions_it_came_from(built, sent, engineer_client):
    first = finish(analysis_services.analysis_request(site=built))
    body = engineer_client.get(f"/api/sites/{built.pk}/qra/").json()
    versions = body["versions"]
    assert versions["analysis_id"] == first.pk and versions["mf_table_version"] == 1
    assert versions["vulnerability_version"] == vulnerability_version(site=built)
    # no SectionReach rows in this fake analysis: the scenarios come with the reaches
    assert versions["scenarios"] == []
