"""Admin of the risk history (read-only)."""

from __future__ import annotations

from django.contrib import admin

from risk.qra.models import RiskSnapshot


@admin.register(RiskSnapshot)
class RiskSnapshotAdmin(admin.ModelAdmin):
    """The risk history: each section's QRA with the input versions it came from (read-only)."""

    list_display = (
        "section",
        "fragmentation",
        "fences",
        "total_risk",
        "mf_table_version",
        "vulnerability_version",
        "analysis",
        "created",
    )
    list_filter = ("site", "fragmentation", "fences")
    ordering = ("-created",)

    def has_add_permission(self, request):
        return False

    def has_change_permission(self, request, obj=None):
        return False
