"""Admin of calibration runs: results, the sensitivity plot (inline SVG), and an
action that applies the best set to the run's site."""

from __future__ import annotations

from django.contrib import admin, messages
from django.core.exceptions import ValidationError
from django.utils.html import format_html
from django.utils.safestring import mark_safe

from risk.admin.base import ReadOnlyInline
from risk.calibration import services as calibration
from risk.calibration.models import CalibrationEvaluation, CalibrationRun


class CalibrationEvaluationInline(ReadOnlyInline):
    model = CalibrationEvaluation
    fields = (
        "index",
        "stage",
        "batch",
        "status",
        "parameters_text",
        "epsilons_text",
        "objective",
        "worker",
        "elapsed_s",
    )
    readonly_fields = fields
    ordering = ("index",)

    @admin.display(description="parameters")
    def parameters_text(self, obj):
        return ", ".join(f"{k}={v:.5g}" for k, v in sorted((obj.parameters or {}).items()))

    @admin.display(description="epsilons")
    def epsilons_text(self, obj):
        e = obj.epsilons or {}
        from simulator.calibration import CRITERIA

        return ", ".join(f"{k}={e[k]:.4g}" for k in CRITERIA if k in e) or obj.error


@admin.register(CalibrationRun)
class CalibrationRunAdmin(admin.ModelAdmin):
    """Read-only results of a calibration; the action copies the best set to the run's site."""

    list_display = (
        "name",
        "site",
        "status",
        "n_evaluations",
        "best_objective",
        "wall_time_s",
        "created",
    )
    list_filter = ("status",)
    actions = ["apply_to_site"]
    inlines = [CalibrationEvaluationInline]
    fields = (
        "name",
        "site",
        "status",
        "error",
        "results",
        "sensitivity_plot",
        "parameter_ranges",
        "repetitions",
        "simulation_seed",
        "search",
        "seed",
        "n_evaluations",
        "wall_time_s",
        "created",
        "started",
        "finished",
    )
    readonly_fields = fields

    def has_add_permission(self, request, obj=None):
        return False  # runs are started by calibration_start (they need a target)

    @admin.display(description="best set")
    def results(self, obj):
        if not obj.best_parameters:
            return "-"
        from simulator.calibration import CRITERIA, ParameterSpace

        ranges = obj.parameter_ranges or {}
        best = obj.best_parameters
        space = ParameterSpace(ranges, (obj.search or {}).get("references"))
        searched = space.coordinates_of(best)
        edges = space.at_edges(best)
        rows = "".join(
            format_html(
                "<tr><td>{}</td><td>{}</td><td>[{}, {}]</td><td>{}</td></tr>",
                k,
                f"{v:.6g}",
                *(f"{b:.4g}" for b in ranges[k]),
                f"at the {edges[k]} end: widen the range" if k in edges else "",
            )
            for k, v in sorted(searched.items())
        ) + "".join(  # simulator parameters set through a law coordinate
            format_html("<tr><td>{}</td><td>{}</td><td>derived</td><td></td></tr>", k, f"{v:.6g}")
            for k, v in sorted(best.items())
            if k not in searched
        )
        eps = obj.best_epsilons or {}
        erows = "".join(
            format_html("<tr><td>{}</td><td>{}</td></tr>", k, f"{eps[k]:.5g}")
            for k in (*CRITERIA, "objective", "fragments")
            if k in eps
        )
        return format_html(
            "<table><tr><th>parameter</th><th>best</th><th>range</th><th></th></tr>{}</table>"
            "<table><tr><th>criterion</th><th>value</th></tr>{}</table>",
            mark_safe(rows),
            mark_safe(erows),
        )

    @admin.display(description="sensitivity (one at a time, around the best set)")
    def sensitivity_plot(self, obj):
        if not obj.sensitivity:
            return "-"
        from simulator.calibration import sensitivity_svg

        # built from numbers and html-escaped parameter names only
        return mark_safe(sensitivity_svg(obj.sensitivity))  # noqa: S308

    @admin.action(description="Apply the best set to the run's site")
    def apply_to_site(self, request, queryset):
        if not request.user.has_perm("risk.change_site"):
            self.message_user(request, "You may not change sites.", messages.ERROR)
            return
        for run in queryset.select_related("site"):
            try:
                site = calibration.calibration_apply(run=run)
            except ValidationError as exc:
                self.message_user(request, f"{run.name}: {' '.join(exc.messages)}", messages.ERROR)
                continue
            self.message_user(
                request,
                f"{run.name}: best set applied to {site}; the site is marked stale.",
                messages.SUCCESS,
            )
