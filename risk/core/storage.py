"""A Django storage in the database (``StoredFile`` rows), for deployments on several hosts.

Set ``ROCKRISK_STORAGE=database`` (rockrisk/settings/base.py) and every file a FileField
stores (DEMs, land covers, the scenarios' GeoTIFFs) lives in PostgreSQL: a worker on another
host reads the DEM and writes the rasters where the web server finds them. Files are read
whole (``_open`` returns an in-memory file): fine for rasters of tens of MB; for larger ones
use an object store (django-storages, docs/deployment.md). Code that reads stored files goes
through the storage API (``field_file.open("rb")``, ``default_storage.open(name)``), never
``.path``, so any storage works.
"""

from __future__ import annotations

import posixpath
from io import BytesIO

from django.core.files.base import File
from django.core.files.storage import Storage
from django.db import transaction
from django.utils.deconstruct import deconstructible

from risk.core.models import StoredFile

__all__ = ["DatabaseStorage"]


@deconstructible(path="risk.core.storage.DatabaseStorage")
class DatabaseStorage(Storage):
    """Files as rows of ``StoredFile`` (name, bytes). Names are relative POSIX paths."""

    def _open(self, name: str, mode: str = "rb") -> File:
        if "w" in mode or "a" in mode or "+" in mode:
            raise ValueError("DatabaseStorage opens files for reading only; save() writes")
        try:
            row = StoredFile.objects.only("content").get(name=self._clean(name))
        except StoredFile.DoesNotExist:
            raise FileNotFoundError(f"no stored file named {name!r}") from None
        return File(BytesIO(bytes(row.content)), name=name)

    def _save(self, name: str, content) -> str:
        name = self._clean(name)
        if hasattr(content, "seek"):
            content.seek(0)
        data = b"".join(content.chunks()) if hasattr(content, "chunks") else content.read()
        with transaction.atomic():
            StoredFile.objects.update_or_create(
                name=name, defaults={"content": data, "size": len(data)}
            )
        return name

    def exists(self, name: str) -> bool:
        return StoredFile.objects.filter(name=self._clean(name)).exists()

    def delete(self, name: str) -> None:
        StoredFile.objects.filter(name=self._clean(name)).delete()

    def size(self, name: str) -> int:
        row = StoredFile.objects.filter(name=self._clean(name)).values_list("size", flat=True)
        if not row:
            raise FileNotFoundError(f"no stored file named {name!r}")
        return int(row[0])

    def url(self, name: str) -> str:
        from django.conf import settings

        return posixpath.join(settings.MEDIA_URL, self._clean(name))

    def listdir(self, path: str):
        prefix = self._clean(path).rstrip("/") + "/" if path else ""
        names = StoredFile.objects.filter(name__startswith=prefix).values_list("name", flat=True)
        dirs, files = set(), []
        for name in names:
            rest = name[len(prefix) :]
            if "/" in rest:
                dirs.add(rest.split("/", 1)[0])
            else:
                files.append(rest)
        return sorted(dirs), sorted(files)

    def get_modified_time(self, name: str):
        return StoredFile.objects.get(name=self._clean(name)).modified

    get_created_time = get_modified_time

    @staticmethod
    def _clean(name: str) -> str:
        cleaned = posixpath.normpath(str(name).replace("\\", "/")).lstrip("/")
        if cleaned.startswith("..") or cleaned in ("", "."):
            raise ValueError(f"invalid stored file name {name!r}")
        return cleaned
