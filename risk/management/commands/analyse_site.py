"""Analyse a site: build the scenario matrix, run it on the Celery workers, print the QRA."""

import time

from django.contrib.auth import get_user_model
from django.core.management.base import BaseCommand, CommandError

from risk.analyses import selectors as analysis_selectors
from risk.analyses import services as analysis_services
from risk.analyses.models import Analysis
from risk.qra import selectors as qra_selectors
from risk.sites.models import Site


class Command(BaseCommand):
    help = (
        "Request an analysis of a site (every volume class x fragmentation on/off x fences "
        "on/off), send it to the running Celery workers and, with --wait, follow its progress "
        "and print the risk per trail section."
    )

    def add_arguments(self, parser):
        parser.add_argument("--site", required=True, help="site slug")
        parser.add_argument("--wait", action="store_true", help="wait for the workers to finish")
        parser.add_argument("--timeout", type=float, default=1800.0, help="s, with --wait")

    def handle(self, *args, site: str, wait: bool, timeout: float, **options):
        try:
            site_obj = Site.objects.get(slug=site)
        except Site.DoesNotExist as exc:
            raise CommandError(f"no site with slug {site!r}") from exc
        user = get_user_model().objects.filter(is_staff=True).order_by("id").first()
        analysis = analysis_services.analysis_request(site=site_obj, user=user)
        sent = analysis_services.analysis_enqueue(analysis.id)
        self.stdout.write(f"    analysis {analysis.id}: {sent} chunks sent to the workers")
        if not wait:
            return
        started = time.monotonic()
        last = -1
        while True:
            analysis.refresh_from_db()
            progress = analysis_selectors.analysis_progress(analysis)
            if progress["chunks_done"] != last:
                last = progress["chunks_done"]
                self.stdout.write(
                    f"    {progress['chunks_done']}/{progress['chunks_total']} chunks "
                    f"({time.monotonic() - started:.0f} s)"
                )
            if analysis.status == Analysis.Status.DONE:
                break
            if analysis.status == Analysis.Status.FAILED:
                raise CommandError(f"analysis {analysis.id} failed: {analysis.error}")
            if time.monotonic() - started > timeout:
                raise CommandError(
                    f"analysis {analysis.id} not done after {timeout:.0f} s: are workers running?"
                )
            time.sleep(1.0)
        wall = time.monotonic() - started
        self.stdout.write(f"    analysis {analysis.id} done in {wall:.1f} s")
        for fragmentation in (False, True):
            for fences in (False, True):
                qra = qra_selectors.site_qra(
                    site=site_obj, fragmentation=fragmentation, fences=fences
                )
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
