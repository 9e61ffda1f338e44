"""The checks of a file read from the server: a saved local path, a known suffix, a size limit.

Only a saved, server-side path is opened (never a URL or a GDAL virtual file system), and its
size is checked before anything reads it: Django's upload settings do not cap a file's size.
Used by the raster checks (``risk.sites.rasters``), the vector importers
(``risk.sites.importers``) and the inventory uploads (``risk.inventory.parsing``); each
caller puts the message in its own form (a field's error, the file's name in front).
"""

from __future__ import annotations

import os
from collections.abc import Collection
from pathlib import Path

from django.core.exceptions import ValidationError


def local_file(
    path,
    *,
    max_bytes: int,
    limit_setting: str,
    suffixes: Collection[str] | None = None,
    formats: str = "",
) -> Path:
    """``path`` as a ``Path`` once it is a saved local file, of one of ``suffixes`` (lower-case,
    with the dot; any when None) and at most ``max_bytes`` bytes.

    Raises ``ValidationError`` with one message without a trailing full stop, naming the
    setting ``limit_setting`` when the file is too large; ``formats`` completes the message of
    an unsupported suffix ("use ...").
    """
    text = os.fspath(path)
    if "://" in text or text.startswith("/vsi"):
        raise ValidationError(f"only a saved local file can be read, not {text!r}")
    file_path = Path(text)
    if not file_path.is_file():
        raise ValidationError(f"no such file: {text}")
    suffix = file_path.suffix.lower()
    if suffixes is not None and suffix not in suffixes:
        raise ValidationError(f"unsupported file type {suffix!r}; use {formats}")
    size = file_path.stat().st_size
    if size > max_bytes:
        raise ValidationError(
            f"the file is {size} bytes, above the limit of {max_bytes} bytes ({limit_setting})"
        )
    return file_path
