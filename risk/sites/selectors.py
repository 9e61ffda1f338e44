"""Selectors of the sites: reads of a site's inputs that the admin pages show."""

from __future__ import annotations

from typing import Any

from risk.sites.models import Site

__all__ = ["active_table_frequencies"]


def active_table_frequencies(site: Site) -> list[dict[str, Any]]:
    """The active table's rows: [{'label', 'lower_m3', 'upper_m3', 'annual_frequency'}]."""
    table = site.mf_tables.filter(is_active=True).first()
    if table is None:
        return []
    return [
        {
            "label": row.volume_class.label,
            "lower_m3": row.volume_class.lower_m3,
            "upper_m3": row.volume_class.upper_m3,
            "annual_frequency": row.annual_frequency,
        }
        for row in table.rows.select_related("volume_class").order_by("volume_class__order")
    ]
