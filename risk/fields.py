"""Geometry fields stored in each site's own projected SRID (docs/adr/0002-one-srid-per-site.md).

A GeoDjango field has one SRID per column; RockRisk keeps every site in the projected CRS of its
DEM (metres), and sites differ. These fields declare SRID 0, which PostGIS reads as "any SRID per
row"; the project's database backend (``rockrisk.db.postgis``) never transforms values to SRID 0.
Rules that follow:

- a value must carry its SRID (services transform input to ``site.srid`` and reject geometries
  without one);
- spatial lookups compare geometries of one site only (filter by site first): PostGIS raises
  "Operation on mixed SRID geometries" otherwise;
- units are metres: the fields report a projected, non-geodetic SRID to distance lookups.
"""

from django.contrib.gis.db import models


class _SiteSRIDMixin:
    def __init__(self, *args, **kwargs):
        kwargs["srid"] = 0
        super().__init__(*args, **kwargs)

    def deconstruct(self):
        name, path, args, kwargs = super().deconstruct()
        kwargs.pop("srid", None)
        return name, path, args, kwargs

    def geodetic(self, connection) -> bool:
        return False

    def units(self, connection):
        return 1.0, "metre"

    def units_name(self, connection) -> str:
        return "metre"

    def get_srid(self, obj):
        if obj.srid in (None, 0, -1):
            raise ValueError(
                "A site geometry needs an SRID: transform it to the site's SRID before saving"
            )
        return obj.srid


class SiteGeometryField(_SiteSRIDMixin, models.GeometryField):
    """Any geometry type, in the site's SRID."""


class SitePointField(_SiteSRIDMixin, models.PointField):
    """A point in the site's SRID (m)."""


class SiteLineStringField(_SiteSRIDMixin, models.LineStringField):
    """A line in the site's SRID (m)."""


class SitePolygonField(_SiteSRIDMixin, models.PolygonField):
    """A polygon in the site's SRID (m)."""


class SiteMultiPolygonField(_SiteSRIDMixin, models.MultiPolygonField):
    """A multipolygon in the site's SRID (m)."""
