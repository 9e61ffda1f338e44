"""Starting, estimating, cancelling and resuming analyses; the fair dispatcher; the watchdog
and the bounded attempts (the services, on the real database and broker; the end-to-end runs
with worker processes are in tests/pipeline/)."""

from __future__ import annotations

from datetime import timedelta

import pytest
from django.core.exceptions import ValidationError
from django.db import OperationalError, connection
from django.db.models.functions import Now
from django.utils import timezone

from risk.analyses import services as analysis_services
from risk.core.status import Status
from risk.models import Analysis, Chunk, Scenario
from risk.pipeline import chunks, control, dispatch, watchdog
from tests.risk import factories as f

pytestmark = pytest.mark.django_db


@pytest.fixture
def ready(site_with_classes):
    f.SourceAreaFactory(site=site_with_classes)
    return site_with_classes


def _start(site, **kwargs):
    return control.analysis_start(site=site, confirm=True, **kwargs)


def test_the_estimate_pilots_every_scenario_to_simulate(ready):
    from risk.analyses import estimate as cost

    estimate = control.analysis_estimate(site=ready)
    assert len(estimate.scenarios) == 24
    harm = ready.parameters.get("harm_volume_m3", 1e-3)
    largest = {vc.label: max(vc.representative_volumes) for vc in ready.volume_classes.all()}
    for s in estimate.scenarios:
        ratio = largest[s.volume_class] / harm
        # every harmful fragment of a large fragmenting block flies (no fragment budget): its
        # cost is modelled from V / harm volume instead of a pilot held in the request
        modelled = s.fragmentation and ratio > cost.BOUNDED_PILOT_MAX_RATIO
        assert s.method == ("model" if modelled else "pilot"), s
        assert s.seconds_per_release > 0
        if modelled:
            assert s.seconds_per_release == pytest.approx(cost.BOUNDED_SECONDS_PER_RATIO * ratio)
    assert estimate.compute_s == pytest.approx(sum(s.compute_s for s in estimate.scenarios))
    assert estimate.wall_s == pytest.approx(estimate.compute_s / estimate.workers)
    body = estimate.to_dict()
    assert body["message"].startswith("estimated")
    if any(s.method == "model" for s in estimate.scenarios):
        assert "modelled, not piloted" in " ".join(estimate.notes)


def test_above_the_ceilings_the_start_needs_a_confirmation_or_is_refused(ready, settings):
    settings.ROCKRISK_ESTIMATE_CONFIRM_S = 0
    with pytest.raises(control.EstimateNeedsConfirmation, match="confirm to start") as caught:
        control.analysis_start(site=ready)
    assert caught.value.estimate.needs_confirmation and not Analysis.objects.exists()
    analysis = control.analysis_start(site=ready, confirm=True)
    assert analysis.status == Status.RUNNING
    control.analysis_cancel(analysis=analysis)
    settings.ROCKRISK_ESTIMATE_MAX_S = 0
    with pytest.raises(control.EstimateNeedsConfirmation, match="ROCKRISK_ESTIMATE_MAX_S"):
        control.analysis_start(site=ready, confirm=True)  # refused, confirmed or not
    assert Analysis.objects.count() == 1


def test_an_absurd_release_count_is_refused_by_the_estimate(ready, settings):
    # above the default ROCKRISK_MAX_RELEASES the request itself is refused (tests/risk/
    # test_door.py); with the limits raised, the estimate's ceiling still holds
    settings.ROCKRISK_MAX_RELEASES = 50_000_000
    settings.ROCKRISK_MAX_CHUNKS_PER_ANALYSIS = 10**7
    ready.parameters = {**ready.parameters, "n_releases": 50_000_000, "chunk_size": 1000}
    ready.save()
    with pytest.raises(control.EstimateNeedsConfirmation) as caught:
        control.analysis_start(site=ready, confirm=True)
    assert caught.value.estimate.refused and "reduce the releases" in str(caught.value)
    assert not Analysis.objects.exists() and not Chunk.objects.exists()


def test_start_plans_round_0_and_sends_what_the_in_flight_limit_allows(
    ready, broker_queue, django_capture_on_commit_callbacks, settings
):
    settings.ROCKRISK_MAX_CHUNKS_IN_FLIGHT = 5
    with django_capture_on_commit_callbacks(execute=True):
        analysis = _start(ready)
    scenarios = list(analysis.scenarios.all())
    assert all(s.releases_planned == s.n_releases == 30 for s in scenarios)
    assert all(s.cost_per_release_s > 0 for s in scenarios)  # the pilot's
    sent = sorted(broker_queue.args("risk.run_chunk"))
    assert len(sent) == 5 and sent == f.sent_chunk_ids(analysis.pk)


def test_the_dispatcher_takes_turns_between_analyses(ready, broker_queue, settings):
    settings.ROCKRISK_MAX_CHUNKS_IN_FLIGHT = 0  # hold everything back while both start
    big = _start(ready)
    other = f.SiteFactory()
    f.SourceAreaFactory(site=other)
    from risk.sites import services

    services.volume_classes_replace(
        site=other,
        classes=[{"label": "a", "lower_m3": 0, "upper_m3": None, "representative_volumes": [1]}],
    )
    small = _start(other)
    assert Chunk.objects.filter(status=Status.SENT).count() == 0
    settings.ROCKRISK_MAX_CHUNKS_IN_FLIGHT = 6
    assert dispatch.dispatch() == 6
    sent = Chunk.objects.filter(status=Status.SENT)
    per_analysis = {a: sent.filter(scenario__analysis=a).count() for a in (big.pk, small.pk)}
    assert per_analysis == {big.pk: 3, small.pk: 3}  # round robin, not FIFO
    # in flight at the limit: nothing more until a chunk finishes
    assert dispatch.dispatch() == 0


def test_cancel_drops_the_queue_and_keeps_the_previous_results(ready, broker_queue):
    previous = f.done_analysis(ready, [])
    analysis = _start(ready, force_full=True)
    # a quarter of one scenario's releases ran before the cancel
    scenarios = list(Scenario.objects.filter(analysis=analysis).order_by("pk"))
    Scenario.objects.filter(pk=scenarios[0].pk).update(releases_done=scenarios[0].n_releases // 4)
    cancelled = control.analysis_cancel(analysis=analysis)
    assert cancelled.status == Status.CANCELLED and cancelled.cancel_requested
    # the progress reported is the share really done, not 1.0
    from risk.analyses import selectors

    progress = selectors.analysis_progress(cancelled)
    planned = sum(s.n_releases for s in scenarios)
    assert progress["releases_total"] == planned
    assert progress["fraction"] == pytest.approx((scenarios[0].n_releases // 4) / planned)
    assert not Chunk.objects.filter(
        scenario__analysis=analysis, status__in=[Status.QUEUED, Status.SENT, Status.RUNNING]
    ).exists()
    assert ready.analyses.latest_done() == previous
    ready.refresh_from_db()
    assert ready.stale and "cancelled" in ready.stale_reasons[-1]["reason"]
    with pytest.raises(ValidationError, match="already cancelled"):
        control.analysis_cancel(analysis=analysis)
    with pytest.raises(ValidationError, match="already done"):
        control.analysis_cancel(analysis=previous)
    with pytest.raises(ValidationError, match="cancelled: start a new analysis"):
        control.analysis_resume(analysis=analysis)
    # a chunk that was running when it was cancelled neither runs nor stores
    chunk = Chunk.objects.filter(scenario__analysis=analysis).first()
    assert chunks.chunk_run(chunk_id=chunk.pk) == "already cancelled"


def test_a_chunk_whose_site_was_deleted_is_dropped_quietly(ready):
    # a queued task outlives its site (deleted while the task waited in the broker): the
    # task ends as "gone", with no error and nothing written
    analysis = _start(ready)
    chunk_id = Chunk.objects.filter(scenario__analysis=analysis).first().pk
    ready.delete()  # the site, and with it its analyses, scenarios and chunks
    assert not Chunk.objects.filter(pk=chunk_id).exists()
    assert chunks.chunk_run(chunk_id=chunk_id) == "gone"


def test_resume_queues_a_failed_analysis_again(ready):
    analysis = _start(ready)
    chunk = Chunk.objects.filter(scenario__analysis=analysis).first()
    from risk.pipeline.finishing import chunk_fail

    chunk_fail(chunk=chunk, message="boom")
    analysis.refresh_from_db()
    assert analysis.status == Status.FAILED and "boom" in analysis.error
    assert f"chunk {chunk.index}" in analysis.error
    queued = control.analysis_resume(analysis=analysis)
    analysis.refresh_from_db()
    assert analysis.status == Status.RUNNING and analysis.error == "" and queued > 0
    chunk.refresh_from_db()
    assert chunk.status in (Status.QUEUED, Status.SENT) and chunk.attempts == 0
    assert not Scenario.objects.filter(analysis=analysis, status=Status.FAILED).exists()
    with pytest.raises(ValidationError, match="is done"):
        control.analysis_resume(analysis=f.done_analysis(f.SiteFactory(), []))


def test_a_chunk_started_too_often_fails_its_analysis_without_running(ready, settings):
    analysis = _start(ready)
    chunk = Chunk.objects.filter(scenario__analysis=analysis).order_by("id").first()
    Chunk.objects.filter(pk=chunk.pk).update(attempts=settings.ROCKRISK_CHUNK_MAX_ATTEMPTS)
    assert chunks.chunk_run(chunk_id=chunk.pk) == "failed: too many attempts"
    chunk.refresh_from_db()
    analysis.refresh_from_db()
    assert chunk.status == Status.FAILED and analysis.status == Status.FAILED
    assert "ROCKRISK_CHUNK_MAX_ATTEMPTS" in analysis.error


def test_the_watchdog_sends_again_what_a_dead_worker_held(ready, settings):
    analysis = _start(ready)
    running, silent, lost, spent = list(
        Chunk.objects.filter(scenario__analysis=analysis).order_by("id")[:4]
    )
    long_ago = timezone.now() - timedelta(seconds=settings.ROCKRISK_STALE_AFTER_S + 60)
    now = timezone.now()
    Chunk.objects.filter(pk=running.pk).update(status=Status.RUNNING, heartbeat=now, attempts=1)
    Chunk.objects.filter(pk=silent.pk).update(
        status=Status.RUNNING, heartbeat=long_ago, attempts=1, worker="w1"
    )
    Chunk.objects.filter(pk=lost.pk).update(
        status=Status.SENT,
        sent=timezone.now() - timedelta(seconds=settings.ROCKRISK_RESEND_AFTER_S + 60),
    )
    Chunk.objects.filter(pk=spent.pk).update(
        status=Status.RUNNING, heartbeat=long_ago, attempts=settings.ROCKRISK_CHUNK_MAX_ATTEMPTS
    )
    report = watchdog.sweep()
    assert report["lost"] == 1 and report["resent"] >= 1 and report["failed"] == 1
    for chunk in (running, silent, lost, spent):
        chunk.refresh_from_db()
    assert running.status == Status.RUNNING  # alive: left alone
    assert silent.status in (Status.QUEUED, Status.SENT) and "went silent" in silent.error
    assert lost.status in (Status.QUEUED, Status.SENT)
    assert spent.status == Status.FAILED
    analysis.refresh_from_db()
    assert analysis.status == Status.FAILED and "went silent" in analysis.error


def test_a_retry_after_the_store_takes_the_steps_an_outage_cut_short(ready, monkeypatch):
    """The database goes away after a chunk's result is committed, before its scenario's
    round is checked: the task's retry finds the chunk done and checks the round itself
    (otherwise the scenario waits, complete, for the watchdog)."""
    analysis = _start(ready)
    scenario = analysis.scenarios.order_by("id").first()
    *others, last = list(scenario.chunks.order_by("release_start"))
    for chunk in others:
        assert chunks.chunk_run(chunk_id=chunk.pk) == "stored"

    def outage(**kwargs):
        raise OperationalError("server closed the connection unexpectedly")

    with monkeypatch.context() as patch:
        patch.setattr(chunks, "scenario_round_check", outage)
        with pytest.raises(OperationalError):
            chunks.chunk_run(chunk_id=last.pk)
    last.refresh_from_db()
    scenario.refresh_from_db()
    assert last.status == Status.DONE and scenario.status == Status.RUNNING

    assert chunks.chunk_run(chunk_id=last.pk) == "already done"  # the retry
    scenario.refresh_from_db()
    planned = scenario.chunks.exclude(status=Status.DONE).exists()
    assert scenario.status == Status.DONE or planned, "the round was checked"


def _database_now():
    with connection.cursor() as cursor:
        cursor.execute("SELECT statement_timestamp()")
        return cursor.fetchone()[0]


def test_hosts_with_skewed_clocks_agree_through_the_database_clock(ready, settings, monkeypatch):
    """The sends and heartbeats are stamped, and their ages measured, on the database's
    clock: a worker host 20 minutes behind is not taken for dead by a watchdog on a host 20
    minutes ahead, and a really silent worker is still found."""
    real_now = timezone.now
    skew = timedelta(minutes=20)
    monkeypatch.setattr(timezone, "now", lambda: real_now() - skew)  # dispatcher, worker host
    analysis = _start(ready)
    sent = Chunk.objects.filter(scenario__analysis=analysis, status=Status.SENT).order_by("id")
    running, silent, waiting = list(sent[:3])
    assert chunks._claim(running, "behind@host") == 1
    assert chunks._claim(silent, "dead@host") == 1
    Chunk.objects.filter(pk=silent.pk).update(
        heartbeat=Now() - timedelta(seconds=settings.ROCKRISK_STALE_AFTER_S + 5)
    )
    now = _database_now()
    for chunk in (running, waiting):
        chunk.refresh_from_db()
    assert abs(running.heartbeat - now) < timedelta(seconds=30)
    assert abs(running.started - now) < timedelta(seconds=30)
    assert abs(waiting.sent - now) < timedelta(seconds=30)

    monkeypatch.setattr(timezone, "now", lambda: real_now() + skew)  # the beat's host
    report = watchdog.sweep()
    assert report["lost"] == 1 and report["resent"] == 0
    for chunk in (running, silent, waiting):
        chunk.refresh_from_db()
    assert running.status == Status.RUNNING and waiting.status == Status.SENT
    assert silent.status in (Status.QUEUED, Status.SENT) and "went silent" in silent.error


def test_unchanged_scenarios_are_reused_and_a_full_rerun_simulates_them(ready):
    first = _start(ready)
    Chunk.objects.filter(scenario__analysis=first).update(status=Status.DONE)
    Scenario.objects.filter(analysis=first).update(status=Status.DONE, releases_done=30)
    Analysis.objects.filter(pk=first.pk).update(status=Status.DONE, finished=timezone.now())
    again = _start(ready)
    assert again.status == Status.DONE  # everything re-used: done at once
    assert all(s.reused_from_id for s in again.scenarios.all())
    assert not Chunk.objects.filter(scenario__analysis=again).exists()
    full = _start(ready, force_full=True)
    assert full.status == Status.RUNNING and full.force_full
    assert not any(s.reused_from_id for s in full.scenarios.all())
    with pytest.raises(analysis_services.AnalysisBusy, match="still running"):
        _start(ready)
