"""Opening a vector file through OGR (GeoJSON, GeoPackage, Shapefile) and reading its layer.

Shared by the vector importers (``risk.sites.importers``) and the inventory uploads
(``risk.inventory.parsing``). Messages carry no trailing full stop; callers add the file's
name where they want it.
"""

from __future__ import annotations

import os

from django.contrib.gis.gdal import DataSource, GDALException, OGRGeometry, SpatialReference
from django.contrib.gis.gdal.layer import Layer
from django.core.exceptions import ValidationError


def open_layer(path, layer: str | int | None, *, formats: str) -> tuple[DataSource, Layer]:
    """(data source, layer) of the vector file at ``path`` (a checked local file).

    ``layer``: its name or index; None takes the only layer and refuses a file of several.
    ``formats`` names the readable formats in the message of an unreadable file. The data
    source is returned too: the layer is only valid while it is alive.
    """
    try:
        source = DataSource(os.fspath(path))
    except GDALException as exc:
        raise ValidationError(f"not a readable {formats}: {exc}") from exc
    if len(source) == 0:
        raise ValidationError("the file has no layer")
    if layer is None:
        if len(source) > 1:
            names = [lyr.name for lyr in source]
            raise ValidationError(
                f"the file has {len(source)} layers {names}; name the one to read"
            )
        layer = 0
    try:
        return source, source[layer]
    except (IndexError, KeyError, GDALException):
        raise ValidationError(f"no layer {layer!r}") from None


def layer_srs(layer: Layer) -> SpatialReference | None:
    """The layer's CRS, or None when it has none (a Shapefile without .prj, a GeoPackage's
    "Undefined geographic/Cartesian SRS" of srs_id 0 / -1)."""
    srs = layer.srs
    if srs is not None and srs.srid is None and "undefined" in (srs.name or "").lower():
        return None
    return srs


def no_crs_message(layer: Layer) -> str:
    """The message of a layer without a CRS."""
    return f"the layer {layer.name!r} has no CRS; the coordinates cannot be placed on the site"


def feature_geometry(feature) -> OGRGeometry | None:
    """The feature's geometry, or None when it has none (GeoJSON ``"geometry": null``, an
    empty GeoPackage geometry): OGR then returns a null pointer, which Django's
    ``Feature.geom`` reports as a ``GDALException``."""
    try:
        return feature.geom
    except GDALException:
        return None
