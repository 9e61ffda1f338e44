"""Admin of the runs: analyses, scenarios and chunks, read-only, with progress."""

from __future__ import annotations

from django.contrib import admin
from django.db.models import Count, Q
from django.urls import reverse
from django.utils.html import format_html

from risk.admin.base import ReadOnlyAdmin, progress_bar
from risk.analyses.models import Analysis, Chunk, Scenario
from risk.core.status import Status


class ScenarioInline(admin.TabularInline):
    model = Scenario
    fields = [
        "volume_class",
        "fragmentation",
        "fences",
        "n_releases",
        "seed",
        "status",
        "progress_bar",
        "elapsed_s",
        "error",
    ]
    readonly_fields = fields
    extra = 0
    can_delete = False
    show_change_link = True

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False

    @admin.display(description="progress")
    def progress_bar(self, obj):
        return progress_bar(obj.chunks_done, obj.chunks_total)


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
    readonly_fields = [
        "site",
        "status",
        "progress_bar",
        "requested_by",
        "mf_table",
        "created",
        "started",
        "finished",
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
        return (
            super()
            .get_queryset(request)
            .select_related("site", "requested_by")
            .annotate(
                n_chunks=Count("scenarios__chunks"),
                n_done=Count("scenarios__chunks", filter=Q(scenarios__chunks__status=Status.DONE)),
            )
        )

    @admin.display(description="progress")
    def progress_bar(self, obj):
        return progress_bar(getattr(obj, "n_done", 0), getattr(obj, "n_chunks", 0))


class ChunkInline(admin.TabularInline):
    model = Chunk
    fields = [
        "index",
        "release_start",
        "n_releases",
        "status",
        "attempts",
        "worker",
        "elapsed_s",
        "error",
    ]
    readonly_fields = fields
    extra = 0
    can_delete = False

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False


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
        "parameters",
        "status",
        "progress_bar",
        "started",
        "finished",
        "elapsed_s",
        "error",
    ]
    fields = readonly_fields

    def get_queryset(self, request):
        return super().get_queryset(request).select_related("analysis", "volume_class")

    @admin.display(description="progress")
    def progress_bar(self, obj):
        return progress_bar(obj.chunks_done, obj.chunks_total)
