"""Calibration runs of simulator parameters against an inventory event (models).

A :class:`CalibrationRun` searches parameter ranges for the set that best reproduces a target
deposit (thesis 4.3): every :class:`CalibrationEvaluation` is one parameter set scored on the
mean over ``repetitions`` simulated events, run as one Celery task. The plan
(``simulator.calibration.SearchPlan``) is a pure function of the run's settings and of the
completed evaluations, so a run is deterministic given its seed whatever the number of workers.
"""

from __future__ import annotations

from django.core.validators import MinValueValidator
from django.db import models
from django.db.models import Q

from risk.core.status import Status

__all__ = ["CalibrationRun", "CalibrationEvaluation", "CalibrationStage"]


class CalibrationStage(models.TextChoices):
    LHS = "lhs", "Latin hypercube"
    REFINE = "refine", "Refinement"
    SENSITIVITY = "sensitivity", "Sensitivity"


class CalibrationRun(models.Model):
    """One calibration: a target, parameter ranges, search settings, and its results."""

    site = models.ForeignKey(
        "risk.Site",
        on_delete=models.SET_NULL,
        null=True,
        blank=True,
        related_name="calibration_runs",
        help_text="The site whose DEM, source points and parameters are simulated (when no "
        "scene is given) and to which the best set can be applied.",
    )
    name = models.CharField(max_length=200)
    scene = models.JSONField(
        default=dict,
        blank=True,
        help_text="Optional simulator scene mapping (simulator.scene format; synthetic "
        "terrain or a DEM path on the server). Empty: the site's DEM, source points and "
        "parameters, with 'volumes' of the settings (m3) as the released blocks.",
    )
    target = models.JSONField(
        help_text="The target deposit: simulator.calibration.Target JSON (curves rbsd "
        "[log10 m3, %], runout [m, %], cumulative_volume [m, %]; cog [x, y] m; fragments per "
        "event; n_events; description).",
    )
    parameter_ranges = models.JSONField(
        help_text="{name: [low, high]} of the parameters searched (Material field names such "
        "as a1, b2, kna, cone_deg (deg), or SimulationParams scalars), in their units.",
    )
    repetitions = models.PositiveIntegerField(
        default=100,
        validators=[MinValueValidator(1)],
        help_text="Simulated events (independent random streams) averaged per parameter set "
        "(thesis: 1000).",
    )
    simulation_seed = models.BigIntegerField(
        default=0,
        help_text="Seed of the evaluation events (the same events for every set).",
    )
    search = models.JSONField(
        default=dict,
        blank=True,
        help_text="simulator.calibration.SearchSettings fields: n_lhs, refine_batches, "
        "initial_step, min_step (fractions of each range), sensitivity_points, "
        "sensitivity_span; plus 'weights' {criterion: weight} of the objective and 'volumes' "
        "(m3, for a site without scene).",
    )
    seed = models.BigIntegerField(default=0, help_text="Seed of the Latin hypercube.")
    status = models.CharField(max_length=10, choices=Status.choices, default=Status.QUEUED)
    error = models.TextField(blank=True)
    best_parameters = models.JSONField(
        null=True, blank=True, help_text="The best set found ({name: value})."
    )
    best_epsilons = models.JSONField(
        null=True,
        blank=True,
        help_text="Its errors: epsilons rbsd, runout, cumulative_volume; cog_m (m); "
        "fragments_rel; objective; fragments (per event).",
    )
    best_objective = models.FloatField(null=True, blank=True)
    sensitivity = models.JSONField(
        null=True,
        blank=True,
        help_text="One-at-a-time sensitivity around the best set: {name: {values, best, rbsd, "
        "runout, cumulative_volume, objective}}.",
    )
    n_evaluations = models.PositiveIntegerField(default=0)
    wall_time_s = models.FloatField(
        null=True, blank=True, help_text="From start to the last evaluation stored (s)."
    )
    created = models.DateTimeField(auto_now_add=True)
    started = models.DateTimeField(null=True, blank=True)
    finished = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created"]
        constraints = [
            models.CheckConstraint(
                condition=Q(repetitions__gt=0), name="calibration_repetitions_gt_0"
            ),
        ]

    def __str__(self) -> str:
        return f"Calibration {self.name} ({self.status})"


class CalibrationEvaluation(models.Model):
    """One parameter set of a run, scored on the mean of the run's repetitions (one task)."""

    run = models.ForeignKey(CalibrationRun, on_delete=models.CASCADE, related_name="evaluations")
    index = models.PositiveIntegerField(help_text="Order in the plan (0, 1, ...).")
    stage = models.CharField(max_length=12, choices=CalibrationStage.choices)
    batch = models.PositiveIntegerField(default=0, help_text="Batch number within its stage.")
    unit = models.JSONField(help_text="The point in the unit cube of the ranges (sorted names).")
    parameters = models.JSONField(help_text="{name: value} in the parameters' units.")
    epsilons = models.JSONField(null=True, blank=True, help_text="Errors (see the run's).")
    objective = models.FloatField(null=True, blank=True)
    status = models.CharField(max_length=10, choices=Status.choices, default=Status.QUEUED)
    error = models.TextField(blank=True)
    worker = models.CharField(max_length=200, blank=True)
    attempts = models.PositiveIntegerField(default=0)
    elapsed_s = models.FloatField(null=True, blank=True)

    class Meta:
        ordering = ["run", "index"]
        constraints = [
            models.UniqueConstraint(fields=["run", "index"], name="calibration_evaluation_unique"),
        ]

    def __str__(self) -> str:
        return f"{self.run_id}#{self.index} ({self.stage}, {self.status})"
