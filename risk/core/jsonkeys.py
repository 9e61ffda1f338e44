"""How the JSON columns store the per-fragment-count mappings ``{f: value}``."""

from __future__ import annotations

from collections.abc import Mapping


def json_keys(mapping: Mapping) -> dict[str, float]:
    """``{f: value}`` with string keys in increasing ``f``, as a JSON column stores it.

    The keys may be ``int`` or numeric ``str`` (a value read back from a JSON column).
    """
    pairs = sorted(((int(k), v) for k, v in mapping.items()), key=lambda item: item[0])
    return {str(f): value for f, value in pairs}
