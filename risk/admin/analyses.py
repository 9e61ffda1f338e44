"""Admin of the runs: analyses, scenarios and chunks, read-only, with progress; an analysis
can be cancelled or resumed (``risk.pipeline.control``)."""

from __future__ import annotations

from django.contrib import admin, messages
from django.core.exceptions import ValidationError
from django.urls import reverse
from django.utils.html import format_html

from risk.admin.base import ReadOnlyAdmin, ReadOnlyInline, progress_bar
from risk.analyses import selectors as analysis_selectors
from risk.analyses.estimate import format_seconds
from risk.analyses.models import Analysis, Chunk, Scenario
from risk.core.status import Status
from risk.pipeline import control


class ScenarioInline(ReadOnlyInline):
    model = Scenario
    fields = [
        "volume_class",
        "fragmentation",
        "fences",
        "n_releases",
        "seed",
        "status",
        "progress_bar",
        "tracking",
        "stop_reason",
        "elapsed_s",
        "error",
    ]
    readonly_fields = fields
    show_change_link = True

    @admin.display(description="progress")
    def progress_bar(self, obj):
        progress = analysis_selectors.progress_of(obj)
        return progress_bar(progress["releases_done"], progress["releases_total"], "releases")


@admin.register(Analysis)
class AnalysisAdmin(ReadOnlyAdmin):
    list_display = [
        "id",
        "site",
        "status",
        "progress_bar",
        "created",
        "started",
        "finished",
        "requested_by",
    ]
    list_filter = ["status", "site"]
    inlines = [ScenarioInline]
    actions = ["cancel", "resume"]
    readonly_fields = [
        "site",
        "status",
        "progress_bar",
        "time_left",
        "queue_text",
        "estimate_text",
        "requested_by",
        "trigger",
        "force_full",
        "mf_table",
        "created",
        "started",
        "finished",
        "cancel_requested",
        "cancelled_by",
        "error",
        "report",
    ]
    fields = readonly_fields

    @admin.display(description="report")
    def report(self, obj):
        if obj.status != Status.DONE:
            return "when the analysis is done"
        return format_html(
            '<a href="{}" id="analysis-report-html">Report (print-friendly page)</a> · '
            '<a href="{}" id="analysis-report-pdf">PDF</a>',
            reverse("frontend:analysis-report", args=[obj.pk]),
            f"/api/analyses/{obj.pk}/report.pdf",
        )

    def get_queryset(self, request):
        queryset = super().get_queryset(request).select_related("site", "requested_by")
        return analysis_selectors.analyses_with_progress(queryset)

    def get_actions(self, request):
        # read-only for the data, but cancelling and resuming are what an operator does
        actions = super().get_actions(request)
        if not request.user.is_staff:
            actions.pop("cancel", None)
            actions.pop("resume", None)
        return actions

    @admin.display(description="progress")
    def progress_bar(self, obj):
        progress = analysis_selectors.progress_of(obj)
        return progress_bar(progress["releases_done"], progress["releases_total"], "releases")

    @admin.display(description="time left (at most)")
    def time_left(self, obj):
        eta = analysis_selectors.progress_of(obj)["eta_s"]
        return format_seconds(eta) if eta is not None else "-"

    @admin.display(description="queue")
    def queue_text(self, obj):
        if obj.status not in (Analysis.Status.QUEUED, Analysis.Status.RUNNING):
            return "-"
        queue = analysis_selectors.queue_of(obj)
        return f"{queue['in_flight']} chunks in flight, {queue['waiting']} waiting" + (
            f", queued behind {queue['behind']} chunks of other analyses" if queue["behind"] else ""
        )

    @admin.display(description="estimate")
    def estimate_text(self, obj):
        return (obj.estimate or {}).get("message", "-")

    @admin.action(description="Cancel the selected analyses")
    def cancel(self, request, queryset):
        for analysis in queryset:
            try:
                control.analysis_cancel(analysis=analysis, user=request.user)
            except ValidationError as exc:
                self.message_user(request, " ".join(exc.messages), messages.ERROR)
                continue
            self.message_user(request, f"Analysis {analysis.pk} cancelled.", messages.SUCCESS)

    @admin.action(description="Resume the selected analyses (their unfinished chunks again)")
    def resume(self, request, queryset):
        for analysis in queryset:
            try:
                queued = control.analysis_resume(analysis=analysis)
            except ValidationError as exc:
                self.message_user(request, " ".join(exc.messages), messages.ERROR)
                continue
            self.message_user(
                request,
                f"Analysis {analysis.pk} resumed: {queued} chunks queued.",
                messages.SUCCESS,
            )


class ChunkInline(ReadOnlyInline):
    model = Chunk
    fields = [
        "index",
        "round",
        "release_start",
        "n_releases",
        "status",
        "attempts",
        "worker",
        "heartbeat",
        "elapsed_s",
        "error",
    ]
    readonly_fields = fields


@admin.register(Scenario)
class ScenarioAdmin(ReadOnlyAdmin):
    list_display = [
        "id",
        "analysis",
        "volume_class",
        "fragmentation",
        "fences",
        "status",
        "progress_bar",
        "elapsed_s",
    ]
    list_filter = ["status", "fragmentation", "fences", "site"]
    inlines = [ChunkInline]
    readonly_fields = [
        "analysis",
        "site",
        "volume_class",
        "fragmentation",
        "fences",
        "n_releases",
        "seed",
        "chunk_size",
        "tracking",
        "harm_volume_m3",
        "harm_energy_kj",
        "parameters",
        "status",
        "progress_bar",
        "releases_done",
        "cost_per_release_s",
        "stop_rule",
        "stop_reason",
        "ci_half_width",
        "started",
        "finished",
        "elapsed_s",
        "error",
    ]
    fields = readonly_fields

    def get_queryset(self, request):
        return (
            super()
            .get_queryset(request)
            .select_related("analysis", "volume_class")
            .defer("trajectories", "deposit_summary")
        )

    @admin.display(description="progress")
    def progress_bar(self, obj):
        progress = analysis_selectors.progress_of(obj)
        return progress_bar(progress["releases_done"], progress["releases_total"], "releases")
