"""Analysis services: the scenario matrix of an analysis, its seeds and chunks, refused
requests and the hand-off to the workers."""

from __future__ import annotations

import pytest
from django.core.exceptions import ValidationError

from risk.analyses import services as analysis_services
from risk.core.status import Status
from risk.models import (
    Analysis,
    Chunk,
    Scenario,
)
from risk.pipeline import control, planning
from risk.sites import services
from tests.risk import factories as f

pytestmark = pytest.mark.django_db


def _classes(*bounds):
    return [
        {
            "label": f"c{i}",
            "lower_m3": lo,
            "upper_m3": hi,
            "representative_volumes": [lo + 0.5 if hi is None else (lo + hi) / 2],
        }
        for i, (lo, hi) in enumerate(bounds)
    ]


def test_analysis_request_builds_the_scenario_matrix_and_round_0_its_chunks(
    site_with_classes, admin_user
):
    site = site_with_classes
    site.parameters = {"n_releases": 25, "chunk_size": 10, "dt": 0.005}
    site.save()
    f.SourceAreaFactory(site=site)
    analysis = analysis_services.analysis_request(site=site, user=admin_user)
    assert analysis.status == Status.QUEUED and analysis.requested_by == admin_user
    scenarios = list(analysis.scenarios.order_by("volume_class__order", "fragmentation", "fences"))
    assert len(scenarios) == 6 * 2 * 2
    combos = {(s.volume_class.label, s.fragmentation, s.fences) for s in scenarios}
    assert len(combos) == 24
    for scenario in scenarios:
        assert scenario.n_releases == 25 and scenario.chunk_size == 10
        assert scenario.status == Status.QUEUED
        # matrix keys are not simulator params; the reach laws are recorded (ADR 0004)
        assert scenario.parameters == {"dt": 0.005, "width_law": "oblique", "hit_height_m": 2.0}
        assert scenario.tracking == "bounded" and scenario.harm_volume_m3 == 1e-3
        assert scenario.stop_rule["enabled"] and scenario.stop_rule["min_releases"] == 1000
        # no chunks until the pipeline plans round 0: here all 25 releases (fewer than
        # min_releases), in batches of 10 while the cost is unknown
        assert scenario.chunks_total == 0 and not scenario.chunks.exists()
        assert planning.round_chunks_create(scenario) == 3
        chunks = list(scenario.chunks.order_by("index"))
        assert [(c.release_start, c.n_releases) for c in chunks] == [(0, 10), (10, 10), (20, 5)]
        assert scenario.releases_planned == 25 and planning.round_chunks_create(scenario) == 0
    seeds = {}
    for s in scenarios:
        seeds.setdefault(s.volume_class_id, set()).add(s.seed)
    assert all(len(v) == 1 for v in seeds.values())  # common random numbers per class
    assert len({next(iter(v)) for v in seeds.values()}) == 6
    site.refresh_from_db()
    assert not site.stale


def test_seeds_are_deterministic_and_defaults_apply(site_with_classes):
    site = site_with_classes
    site.parameters = {}
    site.save()
    f.SourceAreaFactory(site=site)
    first = analysis_services.analysis_request(site=site)
    Analysis.objects.filter(pk=first.pk).update(status=Status.DONE)
    second = analysis_services.analysis_request(site=site)
    seeds = lambda a: sorted(a.scenarios.values_list("seed", flat=True))  # noqa: E731
    assert seeds(first) == seeds(second)
    scenario = second.scenarios.first()
    assert (scenario.n_releases, scenario.chunk_size) == (
        analysis_services.DEFAULT_N_RELEASES,
        analysis_services.DEFAULT_CHUNK_SIZE,
    )
    # round 0 is the stop rule's min_releases (1000): 10 batches of 100 at an unknown cost,
    # chunks of 6 batches at 3 ms per release (ROCKRISK_CHUNK_SECONDS = 2 s in the tests)
    assert planning.round_chunks_create(scenario) == 10
    other = second.scenarios.exclude(pk=scenario.pk).first()
    other.cost_per_release_s = 0.003
    assert planning.round_chunks_create(other) == 2
    sizes = Chunk.objects.filter(scenario=other).order_by("index").values_list("n_releases")
    assert [n for (n,) in sizes] == [600, 400]


def test_analysis_request_refuses_incomplete_or_busy_sites(site):
    with pytest.raises(ValidationError, match="no volume classes"):
        analysis_services.analysis_request(site=site)
    services.volume_classes_replace(site=site, classes=_classes((0, None)))
    with pytest.raises(ValidationError, match="no source areas"):
        analysis_services.analysis_request(site=site)
    f.SourceAreaFactory(site=site)
    analysis_services.analysis_request(site=site)
    with pytest.raises(ValidationError, match="still queued"):
        analysis_services.analysis_request(site=site)
    assert Analysis.objects.count() == 1 and Scenario.objects.count() == 4


def test_analysis_start_hands_the_analysis_to_the_pipeline(
    site_with_classes, broker_queue, django_capture_on_commit_callbacks
):
    f.SourceAreaFactory(site=site_with_classes)
    with django_capture_on_commit_callbacks(execute=True):
        analysis = control.analysis_start(site=site_with_classes)
    sent = sorted(broker_queue.args("risk.run_chunk"))
    assert sent == f.sent_chunk_ids(analysis.pk) and len(sent) == 8  # the in-flight limit
    assert analysis.status == Status.RUNNING and analysis.started is not None
    assert analysis.estimate["compute_s"] > 0 and len(analysis.estimate["scenarios"]) == 24


def _with_a_huge_class(site) -> None:
    """``site`` with one class of a 1e7 m3 block and a source area."""
    services.volume_classes_replace(
        site=site,
        classes=[{"label": "huge", "lower_m3": 5e6, "upper_m3": None,
                  "representative_volumes": [1e7]}],
    )
    f.SourceAreaFactory(site=site)


def test_a_block_that_would_break_into_too_many_fragments_is_refused_before_anything(site):
    # 1e7 m3 over the default min_fragment_volume 1e-4 m3: up to 1e11 fragments at one impact
    # (800 GB for their list of volumes at worst); refused at the start, naming the class and
    # the volume that would do, and nothing is written
    _with_a_huge_class(site)
    with pytest.raises(ValidationError, match="'huge'.*min_fragment_volume to at least 0.001"):
        control.analysis_start(site=site, confirm=True)
    assert not site.analyses.exists()
    # a coarser smallest fragment makes it possible
    site.parameters = {**(site.parameters or {}), "min_fragment_volume": 0.01}
    site.save(update_fields=["parameters"])
    assert len(analysis_services.scenario_matrix(site=site)) == 4


def test_the_fragment_count_check_takes_the_smallest_fragment_the_scenarios_fly(site):
    # min_fragment_fraction raises the smallest fragment with the class's block (1e-6 of
    # 1e7 m3: 10 m3, at most 1e6 fragments a break): the same huge class is accepted
    _with_a_huge_class(site)
    site.parameters = {**(site.parameters or {}), "min_fragment_fraction": 1e-6}
    site.save(update_fields=["parameters"])
    scenarios = analysis_services.scenario_matrix(site=site)
    assert len(scenarios) == 4
