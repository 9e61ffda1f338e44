"""The one life cycle of the app's runs: analyses, scenarios, chunks, calibrations."""

from django.db import models


class Status(models.TextChoices):
    """The life of an analysis, a scenario, a chunk or a calibration run.

    ``SENT``: a chunk handed to the broker (``risk.pipeline.dispatch``), not yet started.
    ``CANCELLED``: an analysis (and its chunks not done) stopped by a user; its results are
    never used.
    """

    QUEUED = "queued", "Queued"
    SENT = "sent", "Sent to a worker"
    RUNNING = "running", "Running"
    DONE = "done", "Done"
    FAILED = "failed", "Failed"
    CANCELLED = "cancelled", "Cancelled"


#: States an analysis, a scenario or a chunk does not leave by itself.
FINISHED = (Status.DONE, Status.FAILED, Status.CANCELLED)
#: States of a chunk handed to the workers and not finished.
IN_FLIGHT = (Status.SENT, Status.RUNNING)
