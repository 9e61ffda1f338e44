"""Models shared below every room: the files kept in the database.

``StoredFile`` backs :class:`risk.core.storage.DatabaseStorage`, the Django storage that puts
uploaded DEMs, land-cover rasters and the scenarios' GeoTIFFs in PostgreSQL, so that web
servers and workers on several hosts share them without a shared disk or an object store
(``ROCKRISK_STORAGE=database``; docs/deployment.md).
"""

from __future__ import annotations

from django.db import models

__all__ = ["StoredFile"]


class StoredFile(models.Model):
    """One file of the database storage: its name (as a FileField stores it) and its bytes."""

    name = models.CharField(max_length=500, unique=True)
    content = models.BinaryField(help_text="The file's bytes.")
    size = models.PositiveBigIntegerField(help_text="Bytes.")
    created = models.DateTimeField(auto_now_add=True)
    modified = models.DateTimeField(auto_now=True)

    class Meta:
        ordering = ["name"]

    def __str__(self) -> str:
        return f"{self.name} ({self.size} bytes)"
