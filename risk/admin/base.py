"""What the risk admin modules share: geometries as text, read-only admins, progress bars."""

from __future__ import annotations

from django import forms
from django.contrib import admin
from django.contrib.gis.geos import GEOSGeometry
from django.core.exceptions import ValidationError
from django.utils.html import format_html

from risk.core import validators
from risk.fields import SiteGeometryField, SiteLineStringField, SitePointField, SitePolygonField

__all__ = [
    "GEOMETRY_HELP",
    "GeometryTextAdmin",
    "GeometryTextField",
    "ReadOnlyAdmin",
    "progress_bar",
]

GEOMETRY_HELP = (
    "EWKT with its SRID, e.g. SRID=2056;LINESTRING(2600010 1200020, 2600110 1200022), or "
    "GeoJSON (WGS84 unless it has a crs). Transformed to the site's CRS; must be valid and lie "
    "inside the DEM extent."
)


_TYPE_NAMES = {
    "LINESTRING": "LineString",
    "POINT": "Point",
    "POLYGON": "Polygon",
    "MULTIPOLYGON": "MultiPolygon",
}


class GeometryTextField(forms.CharField):
    """A geometry typed as EWKT or GeoJSON in a plain textarea."""

    widget = forms.Textarea(attrs={"rows": 4, "cols": 80})

    def __init__(self, *args, geom_type=None, srid=None, **kwargs):
        kwargs.setdefault("help_text", GEOMETRY_HELP)
        for key in ("max_length", "max_geom_collections"):  # GeoDjango's form-field options
            kwargs.pop(key, None)
        self.geom_type = geom_type or "GEOMETRY"
        super().__init__(*args, **kwargs)

    def prepare_value(self, value):
        if isinstance(value, GEOSGeometry):
            return value.ewkt
        return value

    def to_python(self, value):
        value = super().to_python(value)
        if value in self.empty_values:
            return None
        try:
            geom = validators.parse_geometry(value.strip(), label="geometry")
        except ValidationError as exc:
            raise ValidationError(exc.messages) from exc
        if self.geom_type != "GEOMETRY" and geom.geom_type.upper() != self.geom_type.upper():
            raise ValidationError(
                f"geometry: a {geom.geom_type} was given; expected "
                f"{_TYPE_NAMES.get(self.geom_type, self.geom_type)}."
            )
        return geom

    def has_changed(self, initial, data):
        if isinstance(initial, GEOSGeometry):
            initial = initial.ewkt
        return super().has_changed(initial, data)


GEOMETRY_TEXT = {
    klass: {"form_class": GeometryTextField}
    for klass in (SiteGeometryField, SiteLineStringField, SitePointField, SitePolygonField)
}


class GeometryTextAdmin(admin.ModelAdmin):
    formfield_overrides = GEOMETRY_TEXT


def progress_bar(done: int, total: int, unit: str = "chunks") -> str:
    fraction = done / total if total else 0.0
    return format_html(
        '<progress value="{}" max="{}"></progress> {} / {} {} ({}%)',
        done,
        total or 1,
        done,
        total,
        unit,
        f"{100 * fraction:.0f}",
    )


class ReadOnlyAdmin(admin.ModelAdmin):
    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False


class ReadOnlyInline(admin.TabularInline):
    """An inline table to read: no row added, changed or deleted here."""

    extra = 0
    can_delete = False

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False
