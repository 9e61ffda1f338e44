"""Analyse a site on the Celery workers: estimate, start, follow, cancel or resume; print the
QRA."""

import time

from django.contrib.auth import get_user_model
from django.core.exceptions import ValidationError
from django.core.management.base import BaseCommand, CommandError

from risk.analyses import selectors as analysis_selectors
from risk.analyses.estimate import format_seconds
from risk.analyses.models import Analysis
from risk.core.status import Status
from risk.pipeline import control
from risk.qra import selectors as qra_selectors
from risk.sites.models import Site


class Command(BaseCommand):
    help = (
        "Analyse a site (every volume class x fragmentation on/off x fences on/off) on the "
        "running Celery workers. --estimate prints the cost (a pilot of a few releases per "
        "scenario) and starts nothing; above ROCKRISK_ESTIMATE_CONFIRM_S the start needs "
        "--confirm. --wait follows the progress and prints the risk per trail section. "
        "--cancel ID and --resume ID act on an analysis."
    )

    def add_arguments(self, parser):
        parser.add_argument("--site", help="site slug (to estimate or start)")
        parser.add_argument("--estimate", action="store_true", help="print the cost, start nothing")
        parser.add_argument(
            "--confirm", action="store_true", help="start even above the confirmation ceiling"
        )
        parser.add_argument(
            "--force-full",
            action="store_true",
            help="simulate every scenario again (no re-use of unchanged scenarios)",
        )
        parser.add_argument("--cancel", type=int, metavar="ID", help="cancel analysis ID")
        parser.add_argument("--resume", type=int, metavar="ID", help="resume analysis ID")
        parser.add_argument("--wait", action="store_true", help="wait for the workers to finish")
        parser.add_argument("--timeout", type=float, default=1800.0, help="s, with --wait")

    def handle(self, *args, **options):
        if options["cancel"] is not None:
            return self._cancel(options["cancel"])
        if options["resume"] is not None:
            analysis = self._analysis(options["resume"])
            try:
                queued = control.analysis_resume(analysis=analysis)
            except ValidationError as exc:
                raise CommandError(" ".join(exc.messages)) from exc
            self.stdout.write(f"    analysis {analysis.pk} resumed: {queued} chunks queued")
            if options["wait"]:
                self._wait(analysis, options["timeout"])
            return
        if not options["site"]:
            raise CommandError("give --site SLUG (or --cancel ID / --resume ID)")
        try:
            site = Site.objects.get(slug=options["site"])
        except Site.DoesNotExist as exc:
            raise CommandError(f"no site with slug {options['site']!r}") from exc
        try:
            estimate = control.analysis_estimate(site=site, force_full=options["force_full"])
        except ValidationError as exc:
            raise CommandError(" ".join(exc.messages)) from exc
        self._print_estimate(estimate)
        if options["estimate"]:
            return
        user = get_user_model().objects.filter(is_staff=True).order_by("id").first()
        try:
            analysis = control.analysis_start(
                site=site,
                user=user,
                confirm=options["confirm"],
                force_full=options["force_full"],
                estimate=estimate,
            )
        except control.EstimateNeedsConfirmation as exc:
            hint = "" if exc.estimate.refused else " (add --confirm to start anyway)"
            raise CommandError(f"not started: {exc.estimate.message}{hint}") from exc
        except ValidationError as exc:
            raise CommandError(" ".join(exc.messages)) from exc
        scenarios = list(analysis.scenarios.all())
        reused = sum(1 for s in scenarios if s.reused_from_id)
        chunks = sum(s.chunks_total for s in scenarios)
        self.stdout.write(
            f"    analysis {analysis.pk}: {len(scenarios)} scenarios ({reused} re-used), "
            f"{chunks} chunks in their first round"
        )
        if options["wait"]:
            self._wait(analysis, options["timeout"])
            self._print_qra(site)

    def _analysis(self, analysis_id: int) -> Analysis:
        try:
            return Analysis.objects.get(pk=analysis_id)
        except Analysis.DoesNotExist as exc:
            raise CommandError(f"no analysis {analysis_id}") from exc

    def _cancel(self, analysis_id: int) -> None:
        analysis = self._analysis(analysis_id)
        try:
            control.analysis_cancel(analysis=analysis)
        except ValidationError as exc:
            raise CommandError(" ".join(exc.messages)) from exc
        self.stdout.write(f"    analysis {analysis_id} cancelled")

    def _print_estimate(self, estimate) -> None:
        self.stdout.write("    cost estimate (pilot of the first releases of each scenario):")
        for s in estimate.scenarios:
            self.stdout.write(
                f"      {s.volume_class:<14} fragmentation {'on ' if s.fragmentation else 'off'} "
                f"fences {'on ' if s.fences else 'off'} {s.n_releases:>7} releases x "
                f"{s.seconds_per_release:.4f} s = {format_seconds(s.compute_s)} ({s.method})"
            )
        self.stdout.write(f"    {estimate.message}")

    def _wait(self, analysis: Analysis, timeout: float) -> None:
        started = time.monotonic()
        last = None
        while True:
            analysis.refresh_from_db()
            progress = analysis_selectors.analysis_progress(analysis)
            line = (
                f"    {progress['releases_done']}/{progress['releases_total']} releases, "
                f"{progress['chunks_done']}/{progress['chunks_total']} chunks"
            )
            if progress["eta_s"] is not None:
                line += f", about {format_seconds(progress['eta_s'])} left at most"
            if line != last:
                last = line
                self.stdout.write(f"{line} ({time.monotonic() - started:.0f} s)")
            if analysis.status == Status.DONE:
                break
            if analysis.status in (Status.FAILED, Status.CANCELLED):
                raise CommandError(f"analysis {analysis.pk} {analysis.status}: {analysis.error}")
            if time.monotonic() - started > timeout:
                raise CommandError(
                    f"analysis {analysis.pk} not done after {timeout:.0f} s: are workers running?"
                )
            time.sleep(1.0)
        self.stdout.write(f"    analysis {analysis.pk} done in {time.monotonic() - started:.1f} s")
        for scenario in analysis.scenarios.select_related("volume_class").order_by(
            "volume_class__order", "fragmentation", "fences"
        ):
            self.stdout.write(
                f"      {scenario}: {scenario.releases_done} releases; {scenario.stop_reason}"
            )

    def _print_qra(self, site: Site) -> None:
        for fragmentation in (False, True):
            for fences in (False, True):
                qra = qra_selectors.site_qra(site=site, fragmentation=fragmentation, fences=fences)
                label = (
                    f"fragmentation {'on ' if fragmentation else 'off'}, "
                    f"fences {'on ' if fences else 'off'}"
                )
                worst = max(qra["sections"], key=lambda s: s["total_risk"], default=None)
                worst_text = (
                    f"; worst section {worst['name']}: {worst['total_risk']:.2e}/yr"
                    if worst
                    else ""
                )
                self.stdout.write(f"    {label}: {len(qra['sections'])} sections{worst_text}")
