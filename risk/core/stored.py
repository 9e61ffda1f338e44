"""Reading stored files through Django's storage API, whatever the storage (ADR 0012).

DEMs and land-cover rasters are FileFields: on one host they are files under MEDIA_ROOT, on
several hosts rows of the database storage (or any other Django storage). rasterio and GDAL read
paths, so a process that needs one reads it once through the storage and keeps a local copy
named by its checksum (:func:`local_copy`); :func:`stored_checksum` is what the scenario
fingerprints record. Neither ever calls ``.path``.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from pathlib import Path

from django.conf import settings

__all__ = ["StoredName", "local_copy", "stored_checksum"]

_CHECKSUMS: dict[tuple[str, str, int, str], str] = {}


class StoredName:
    """A stored file named outside a FileField: ``StoredName("dems/x.tif")`` (default
    storage), for :func:`local_copy` and :func:`stored_checksum`."""

    def __init__(self, name: str, storage=None):
        from django.core.files.storage import default_storage

        self.name = name
        self.storage = storage or default_storage

    def __bool__(self) -> bool:
        return bool(self.name)


_BLOCK = 1 << 20


def _identity(field_file) -> tuple[str, str, int, str]:
    """(storage class, name, size, modified time) of a stored file: a cache key that changes
    when the file is replaced."""
    storage = field_file.storage
    size = int(storage.size(field_file.name))
    try:
        modified = storage.get_modified_time(field_file.name).isoformat()
    except (NotImplementedError, AttributeError, OSError):
        modified = ""
    return (type(storage).__name__, field_file.name, size, modified)


def stored_checksum(field_file) -> str | None:
    """sha256 (hex) of a stored file's bytes, cached per (name, size, modification time).

    None without a file; ``"missing:<name>"`` when the name points at nothing readable (the
    simulation would fail anyway, and the name still tells two files apart).
    """
    if not field_file:
        return None
    try:
        key = _identity(field_file)
    except (OSError, ValueError, FileNotFoundError):
        return f"missing:{field_file.name}"
    cached = _CHECKSUMS.get(key)
    if cached is None:
        digest = hashlib.sha256()
        with field_file.storage.open(field_file.name, "rb") as handle:
            for block in iter(lambda: handle.read(_BLOCK), b""):
                digest.update(block)
        cached = _CHECKSUMS[key] = digest.hexdigest()
    return cached


def local_copy(field_file) -> Path:
    """A local path with the bytes of ``field_file`` (for rasterio/GDAL).

    A file of the local file system storage is its own copy. Any other storage's file is
    read once into ``ROCKRISK_CACHE_DIR/<sha256><suffix>`` (written under a temporary name
    and renamed: concurrent readers never see half a file) and reused while its checksum is
    the same.
    """
    if not field_file:
        raise ValueError("no stored file to read")
    storage = field_file.storage
    try:
        path = Path(storage.path(field_file.name))
    except NotImplementedError:
        path = None
    if path is not None and path.is_file():
        return path
    checksum = stored_checksum(field_file)
    if checksum is None or checksum.startswith("missing:"):
        raise FileNotFoundError(f"stored file {field_file.name!r} cannot be read")
    folder = Path(settings.ROCKRISK_CACHE_DIR)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{checksum}{Path(field_file.name).suffix.lower()}"
    if not target.is_file():
        tmp = target.with_name(f".{target.name}.{uuid.uuid4().hex}.tmp")
        try:
            with storage.open(field_file.name, "rb") as source, open(tmp, "wb") as out:
                for block in iter(lambda: source.read(_BLOCK), b""):
                    out.write(block)
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
    return target
