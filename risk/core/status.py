"""The one life cycle of the app's runs: analyses, scenarios, chunks, calibrations."""

from django.db import models


class Status(models.TextChoices):
    """The life of an analysis, a scenario, a chunk or a calibration run."""

    QUEUED = "queued", "Queued"
    RUNNING = "running", "Running"
    DONE = "done", "Done"
    FAILED = "failed", "Failed"
