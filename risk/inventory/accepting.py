"""Accepting an inventory upload: a preview's rows stored in one transaction.

Nothing from a file with errors unless ``accept_valid_rows=True``, and then only the valid rows
(never when the file itself is bad). Accepting marks the inventory accepted and the site stale.
"""

from __future__ import annotations

import datetime as dt

from django.core.exceptions import ValidationError
from django.db import transaction
from django.utils import timezone

from risk.core.services import validated_save
from risk.inventory.models import Inventory, InventoryEvent
from risk.inventory.preview import Preview
from risk.sites.models import Site
from risk.sites.services import site_mark_stale

__all__ = ["inventory_accept", "inventory_create"]


@transaction.atomic
def inventory_accept(*, preview: Preview, accept_valid_rows: bool = False, user=None) -> list:
    """Store a preview's rows in one transaction and mark the inventory accepted, the site stale.

    A file with errors stores nothing unless ``accept_valid_rows`` (then only the valid rows);
    a file-level error (columns, CRS, unreadable) always refuses.
    """
    if preview.file_errors:
        raise ValidationError(preview.errors)
    if preview.invalid_rows and not accept_valid_rows:
        raise ValidationError(
            [f"{len(preview.invalid_rows)} rows have errors; nothing was stored."] + preview.errors
        )
    rows = preview.valid_rows
    if not rows:
        raise ValidationError(f"{preview.filename}: no valid rows to store.")
    inventory = Inventory.objects.select_for_update().get(pk=preview.inventory.pk)
    saved = []
    for row in rows:
        instance = row.instance
        if isinstance(instance, InventoryEvent):
            instance.inventory = inventory
        try:
            saved.append(validated_save(instance))
        except ValidationError as exc:  # changed since the preview (e.g. a label taken)
            raise ValidationError(
                [f"{preview.filename}: {row.where}: {m}" for m in exc.messages]
            ) from exc
    inventory.accepted = True
    inventory.accepted_at = timezone.now()
    inventory.accepted_by = user if getattr(user, "is_authenticated", False) else None
    inventory.save(update_fields=["accepted", "accepted_at", "accepted_by"])
    preview.inventory.accepted = True
    site_mark_stale(
        preview.site, f"inventory {inventory.name!r} accepted ({len(saved)} {preview.kind})"
    )
    return saved


@transaction.atomic
def inventory_create(
    *,
    site: Site,
    name: str,
    observation_start: dt.date,
    observation_end: dt.date,
    notes: str = "",
) -> Inventory:
    """An empty inventory of ``site`` over its observation period (dates, inclusive)."""
    inventory = Inventory(
        site=site,
        name=name,
        observation_start=observation_start,
        observation_end=observation_end,
        notes=notes,
    )
    return validated_save(inventory)
