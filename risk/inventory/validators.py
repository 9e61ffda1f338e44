"""Rules of the inventories shared by the models' ``clean()`` and the upload's row checks."""

from __future__ import annotations

import datetime as dt

from django.core.exceptions import ValidationError
from django.utils import timezone

#: Earliest plausible observation date (sanity check of the periods).
EARLIEST_DATE = dt.date(1000, 1, 1)


def today() -> dt.date:
    """Today in the project's time zone (no date may lie after it)."""
    return timezone.localdate()


def check_period(start: dt.date | None, end: dt.date | None, *, prefix: str = "observation"):
    """An observation period: ordered, not in the future, not before year 1000."""
    if start is None or end is None:
        return
    errors = {}
    if end < start:
        errors[f"{prefix}_end"] = f"{prefix}_end ({end}) is before {prefix}_start ({start})."
    if end > today():
        errors[f"{prefix}_end"] = f"{prefix}_end ({end}) is in the future."
    if start < EARLIEST_DATE:
        errors[f"{prefix}_start"] = f"{prefix}_start ({start}) is before {EARLIEST_DATE}."
    if errors:
        raise ValidationError(errors)
