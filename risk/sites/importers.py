"""Import trail sections, fences and source areas from GeoJSON, GeoPackage or Shapefile (OGR).

All or nothing: every feature is read, reprojected to the site's CRS and validated first; one
bad feature (no CRS, invalid geometry, wrong type, outside the DEM extent, bad attribute)
rejects the whole file with messages naming each bad feature by index and name, and nothing is
written.

Attributes (case-insensitive; the first alias present wins; empty values take the default):

==============  =======================================  =====================================
kind            attribute (aliases)                      default
==============  =======================================  =====================================
all             ``name`` (``nom``, ``label``, ``id``)    ``"<kind> <feature number>"``
sections        ``visitors_per_day`` (``visitors``,      ``defaults['visitors_per_day']``;
                ``f_p``, ``fp``)                         required when not given
sections        ``person_width_m`` (``l_p``, ``lp``,     0.5 m
                ``person_width``)
sections        ``walking_speed_kmh`` (``v_p``, ``vp``,  4 km/h
                ``speed_kmh``, ``walking_speed``)
fences          ``height_m`` (``height``)                ``defaults['height_m']``; required
fences          ``capacity_kj`` (``capacity``,           ``defaults['capacity_kj']``; required
                ``energy_kj``)
sources         ``weight``                               1 (dimensionless)
==============  =======================================  =====================================

Sections and fences must be LineStrings (a MultiLineString of one part is accepted); sources
Polygons, MultiPolygons or Points. Z values are dropped.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from django.conf import settings
from django.contrib.gis.gdal import OGRGeometry
from django.core.exceptions import ValidationError
from django.db import transaction

from risk.core import validators
from risk.core.files import local_file
from risk.core.ogr import feature_geometry, layer_srs, no_crs_message, open_layer
from risk.sites import services
from risk.sites.models import Fence, Site, SourceArea, TrailSection

SUFFIXES = {".geojson", ".json", ".gpkg", ".shp"}


@dataclass(frozen=True)
class Attribute:
    field: str  # model field
    aliases: tuple[str, ...]
    unit: str
    default: Any = None  # None: required unless the caller gives a default


@dataclass(frozen=True)
class Kind:
    key: str  # "sections", "fences", "sources"
    label: str  # "section"
    model: type
    geometry_kinds: tuple[str, ...]
    attributes: tuple[Attribute, ...]


NAME_ALIASES = ("name", "nom", "label", "id")
KINDS: dict[str, Kind] = {
    "sections": Kind(
        "sections",
        "section",
        TrailSection,
        ("LineString",),
        (
            Attribute(
                "visitors_per_day", ("visitors_per_day", "visitors", "f_p", "fp"), "persons/day"
            ),
            Attribute("person_width_m", ("person_width_m", "l_p", "lp", "person_width"), "m", 0.5),
            Attribute(
                "walking_speed_kmh",
                ("walking_speed_kmh", "v_p", "vp", "speed_kmh", "walking_speed"),
                "km/h",
                4.0,
            ),
        ),
    ),
    "fences": Kind(
        "fences",
        "fence",
        Fence,
        ("LineString",),
        (
            Attribute("height_m", ("height_m", "height"), "m"),
            Attribute("capacity_kj", ("capacity_kj", "capacity", "energy_kj"), "kJ"),
        ),
    ),
    "sources": Kind(
        "sources",
        "source",
        SourceArea,
        validators.SOURCE_KINDS,
        (Attribute("weight", ("weight",), "dimensionless", 1.0),),
    ),
}


class ImportErrors(ValidationError):
    """The file was rejected; ``messages`` has one entry per problem, each naming its feature."""


def _open(path: Path, layer: str | int | None):
    """(data source, layer) of a checked local vector file (``risk.core.files``, ``.ogr``)."""
    try:
        local_file(
            path,
            max_bytes=settings.ROCKRISK_MAX_VECTOR_BYTES,
            limit_setting="ROCKRISK_MAX_VECTOR_BYTES",
            suffixes=SUFFIXES,
            formats="GeoJSON (.geojson), GeoPackage (.gpkg) or Shapefile (.shp)",
        )
        return open_layer(path, layer, formats="GeoJSON/GeoPackage/Shapefile")
    except ValidationError as exc:
        raise ValidationError(f"{path.name}: {exc.messages[0]}.") from None


def _field_lookup(layer) -> dict[str, list[int]]:
    """Lower-case field name -> field indexes (OGR's by-name lookup ignores case, so "NAME" and
    "name" would be one field; by index they stay apart)."""
    lookup: dict[str, list[int]] = {}
    for index, name in enumerate(layer.fields):
        lookup.setdefault(name.lower(), []).append(index)
    return lookup


def _value(feature, lookup: Mapping[str, list[int]], aliases) -> Any:
    for alias in aliases:
        for index in lookup.get(alias.lower(), ()):
            value = feature[index].value
            if value not in (None, ""):
                return value
    return None


def _geometry(geom: OGRGeometry, kind: Kind):
    """OGR -> GEOS in its own CRS; one-part multilines become lines; Z dropped."""
    if geom.geom_type.name.startswith("MultiLineString") and "LineString" in kind.geometry_kinds:
        if geom.geom_count != 1:
            raise ValidationError(
                f"a MultiLineString of {geom.geom_count} parts; give one LineString per feature"
            )
        part = geom[0]
        part.srs = geom.srs
        geom = part
    geom.set_3d(False)
    return geom.geos


def features_read(
    *,
    site: Site,
    path: str | Path,
    kind: str,
    defaults: Mapping[str, Any] | None = None,
    layer: str | int | None = None,
) -> list:
    """Read and validate every feature of ``path``; return unsaved, fully cleaned instances.

    Raises ``ImportErrors`` listing every bad feature (index from 1, and name) when any is bad.
    """
    spec = KINDS[kind]
    path = Path(path)
    defaults = dict(defaults or {})
    source, lyr = _open(path, layer)
    if layer_srs(lyr) is None:
        raise ImportErrors(f"{path.name}: {no_crs_message(lyr)} (a Shapefile without .prj?).")
    if len(lyr) == 0:
        raise ImportErrors(f"{path.name}: the layer {lyr.name!r} has no features.")
    lookup = _field_lookup(lyr)
    errors: list[str] = []
    instances = []
    names_seen: dict[str, int] = {}
    existing = set(spec.model.objects.filter(site=site).values_list("name", flat=True))
    for index, feature in enumerate(lyr, start=1):
        name = _value(feature, lookup, NAME_ALIASES)
        name = str(name).strip() if name is not None else f"{spec.label} {index}"
        where = f"{path.name}: feature {index} ({name!r})"
        try:
            if name in names_seen:
                raise ValidationError(f"the name is already used by feature {names_seen[name]}")
            names_seen[name] = index
            if name in existing:
                raise ValidationError(f"site {site.name!r} already has a {spec.label} of that name")
            geom_ogr = feature_geometry(feature)
            if geom_ogr is None:
                raise ValidationError(
                    {
                        "geometry": f"no geometry (null); a {' or '.join(spec.geometry_kinds)} "
                        f"is required"
                    }
                )
            if geom_ogr.srs is None:
                geom_ogr.srs = lyr.srs
            geom = _geometry(geom_ogr, spec)
            if geom.srid is None:
                raise ValidationError(
                    f"its CRS ({lyr.srs.name}) has no EPSG code; reproject the file to an EPSG CRS"
                )
            values: dict[str, Any] = {}
            for attribute in spec.attributes:
                raw = _value(feature, lookup, attribute.aliases)
                if raw is None:
                    raw = defaults.get(attribute.field, attribute.default)
                if raw is None:
                    raise ValidationError(
                        f"no {attribute.field} ({attribute.unit}): add the attribute or give a "
                        f"default"
                    )
                try:
                    values[attribute.field] = float(raw)
                except (TypeError, ValueError):
                    raise ValidationError(
                        f"{attribute.field} = {raw!r} is not a number ({attribute.unit})"
                    ) from None
            geom = validators.site_geometry(
                site=site, geom=geom, kinds=spec.geometry_kinds, label="geometry"
            )
            instance = spec.model(site=site, name=name, geom=geom, **values)
            instance.full_clean()
            instances.append(instance)
        except ValidationError as exc:
            errors.extend(f"{where}: {message}" for message in _flat_messages(exc))
    if errors:
        raise ImportErrors(errors)
    return instances


def _flat_messages(exc: ValidationError) -> list[str]:
    if hasattr(exc, "error_dict"):
        out = []
        for field, items in exc.message_dict.items():
            for message in items:
                out.append(message if message.startswith(field) else f"{field}: {message}")
        return out
    return list(exc.messages)


def features_import(
    *,
    site: Site,
    path: str | Path,
    kind: str,
    defaults: Mapping[str, Any] | None = None,
    layer: str | int | None = None,
) -> list:
    """Import every feature of ``path`` as ``kind`` ("sections", "fences", "sources") or none."""
    instances = features_read(site=site, path=path, kind=kind, defaults=defaults, layer=layer)
    with transaction.atomic():
        return services.features_bulk_create(instances=instances)


def trail_sections_import(*, site: Site, path, defaults=None, layer=None) -> list[TrailSection]:
    return features_import(site=site, path=path, kind="sections", defaults=defaults, layer=layer)


def fences_import(*, site: Site, path, defaults=None, layer=None) -> list[Fence]:
    return features_import(site=site, path=path, kind="fences", defaults=defaults, layer=layer)


def sources_import(*, site: Site, path, defaults=None, layer=None) -> list[SourceArea]:
    return features_import(site=site, path=path, kind="sources", defaults=defaults, layer=layer)
