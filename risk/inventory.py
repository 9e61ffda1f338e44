"""Services of the inventories: upload (preview, then accept) and magnitude-frequency fits.

Upload in two steps. ``inventory_preview`` reads a CSV, GeoJSON or GeoPackage file of one
``kind`` into an inventory, validates every row and writes nothing: a ``Preview`` with the
parsed rows, per-row errors naming the row (or feature) and the field, and file-level errors
(missing or unknown columns, no CRS, unreadable file). ``inventory_accept`` stores it in one
transaction: nothing from a file with errors unless ``accept_valid_rows=True``, and then only the
valid rows (never when the file itself is bad). Accepting marks the inventory accepted and the
site stale.

Columns (case-insensitive; aliases in brackets):

=========  ===================================================================================
kind       columns
=========  ===================================================================================
events     ``volume_m3`` [volume] required; ``date`` or ``date_start`` (+ ``date_end``)
           required; ``label`` [name, id, event]; ``volume_unit``; ``source`` (name of one of
           the site's source areas); ``ibsd`` (JSON list or ';'-separated volumes, in
           volume_unit); ``notes``. A point geometry is the detachment point.
fragments  ``event`` (label of an event of the inventory; or pass ``event=``); ``volume_m3``
           [volume] or ``area_m2`` [area] (converted by the area-volume law) or a polygon
           geometry (its area in the site's CRS, its point on surface); ``volume_unit``. A
           geometry is required.
fences     ``fence`` (name of one of the site's fences), ``observation_start``,
           ``observation_end``, ``blocks`` (integer >= 0) required; ``volume_class`` (label)
           or ``volume_min_m3`` / ``volume_max_m3`` optional; ``volume_unit``; ``notes``.
=========  ===================================================================================

Geometry: GeoJSON and GeoPackage through OGR (their layer's CRS; a GeoJSON without ``crs`` is
WGS84 by RFC 7946); CSV with ``x``/``y`` plus a ``crs`` column ("EPSG:2056" or "2056") or a
declared ``epsg=``, or ``lon``/``lat`` (WGS84 unless a crs is given), or ``wkt``. Input without a
CRS is rejected; geometries are reprojected to the site's SRID and must lie in its extent.

Units: volumes are m3; a ``volume_unit`` column may say ``m3``, ``dm3``, ``l`` (litres) or
``cm3`` and the value is converted to m3; any other unit is an error. Volumes must be > 0.
Dates: ISO ``YYYY-MM-DD`` or a year ``YYYY`` (the whole year, for old events); not in the future;
``date_end >= date_start``; events must overlap the inventory's observation period.
"""

from __future__ import annotations

import csv
import datetime as dt
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from django.conf import settings
from django.contrib.gis.gdal import DataSource, GDALException
from django.contrib.gis.geos import GEOSException, GEOSGeometry, Point
from django.core.exceptions import ValidationError
from django.db import transaction
from django.utils import timezone

from . import mf_fit, services, validators
from .models import (
    DepositFragment,
    Fence,
    FenceInterception,
    Inventory,
    InventoryEvent,
    MagnitudeFrequencyFit,
    MagnitudeFrequencyTable,
    Site,
    SourceArea,
    VolumeClass,
)
from .models_inventory import MEASURED

KINDS = ("events", "fragments", "fences")
SUFFIXES = {".csv", ".geojson", ".json", ".gpkg"}
#: Volume units accepted in a ``volume_unit`` column, and their factor to m3.
VOLUME_UNITS = {"m3": 1.0, "m^3": 1.0, "m³": 1.0, "dm3": 1e-3, "l": 1e-3, "cm3": 1e-6}
#: Earliest plausible observation date (sanity check of the periods).
EARLIEST_DATE = dt.date(1000, 1, 1)
DEFAULT_AREA_VOLUME_LAW = (mf_fit.AREA_VOLUME_COEFFICIENT, mf_fit.AREA_VOLUME_EXPONENT)

GEOMETRY_COLUMNS = {"x", "y", "lon", "lat", "longitude", "latitude", "crs", "epsg", "wkt"}
ALIASES: dict[str, dict[str, tuple[str, ...]]] = {
    "events": {
        "label": ("label", "name", "id", "event"),
        "volume_m3": ("volume_m3", "volume"),
        "date": ("date",),
        "date_start": ("date_start",),
        "date_end": ("date_end",),
        "volume_unit": ("volume_unit", "unit"),
        "source": ("source",),
        "ibsd": ("ibsd",),
        "notes": ("notes", "note"),
    },
    "fragments": {
        "event": ("event",),
        "volume_m3": ("volume_m3", "volume"),
        "area_m2": ("area_m2", "area"),
        "volume_unit": ("volume_unit", "unit"),
        "label": ("label", "name", "id"),
    },
    "fences": {
        "fence": ("fence",),
        "observation_start": ("observation_start",),
        "observation_end": ("observation_end",),
        "blocks": ("blocks", "count"),
        "volume_class": ("volume_class",),
        "volume_min_m3": ("volume_min_m3",),
        "volume_max_m3": ("volume_max_m3",),
        "volume_unit": ("volume_unit", "unit"),
        "notes": ("notes", "note"),
    },
}
REQUIRED: dict[str, tuple[tuple[str, ...], ...]] = {
    # each entry: one of these fields must be a column
    "events": (("volume_m3",), ("date", "date_start")),
    "fragments": (),  # checked per row (volume or area or polygon; event column or event=)
    "fences": (("fence",), ("observation_start",), ("observation_end",), ("blocks",)),
}


def _mark_stale(site: Site, reason: str) -> None:
    """``services.site_mark_stale`` (with its reason) where it exists, else ``_mark_stale``."""
    mark = getattr(services, "site_mark_stale", None)
    if mark is not None:
        mark(site, reason)
    else:
        services._mark_stale(site)


# --------------------------------------------------------------------------------------------
# Preview
# --------------------------------------------------------------------------------------------


@dataclass
class PreviewRow:
    """One row (CSV) or feature (OGR) of an upload: its values and its errors."""

    number: int  # from 1
    where: str  # "row 3" or "feature 3"
    values: dict[str, Any] = field(default_factory=dict)  # cleaned values, for display
    errors: list[str] = field(default_factory=list)  # "field: message"
    instance: Any = None  # the unsaved model instance when valid

    @property
    def valid(self) -> bool:
        return not self.errors


@dataclass
class Preview:
    """What a file would store. Nothing is written by building it."""

    site: Site
    inventory: Inventory
    kind: str
    filename: str
    columns: list[str] = field(default_factory=list)
    rows: list[PreviewRow] = field(default_factory=list)
    file_errors: list[str] = field(default_factory=list)

    @property
    def valid_rows(self) -> list[PreviewRow]:
        return [row for row in self.rows if row.valid] if not self.file_errors else []

    @property
    def invalid_rows(self) -> list[PreviewRow]:
        return [row for row in self.rows if not row.valid]

    @property
    def has_errors(self) -> bool:
        return bool(self.file_errors or self.invalid_rows)

    @property
    def errors(self) -> list[str]:
        """Every message, each naming the file and the row (or feature) and the field."""
        out = [f"{self.filename}: {message}" for message in self.file_errors]
        for row in self.invalid_rows:
            out.extend(f"{self.filename}: {row.where}: {message}" for message in row.errors)
        return out


class _RowError(Exception):
    def __init__(self, field_name: str, message: str):
        super().__init__(f"{field_name}: {message}")
        self.field = field_name


@dataclass
class _RawRow:
    number: int
    values: dict[str, Any]  # lower-case column -> raw value (None / "" = empty)
    geom: GEOSGeometry | None
    geom_error: str | None = None


def _epsg_text(value) -> int:
    text = str(value).strip().upper()
    if text.startswith("EPSG:"):
        text = text[5:]
    try:
        return int(text)
    except ValueError:
        raise _RowError("crs", f"{value!r} is not an EPSG code (e.g. 'EPSG:2056')") from None


def _read_csv(path: Path, epsg: int | None) -> tuple[list[str], list[_RawRow]]:
    with path.open(newline="", encoding="utf-8-sig") as handle:
        reader = csv.reader(handle)
        try:
            header = next(reader)
        except StopIteration:
            raise ValidationError("the file is empty") from None
        columns = [name.strip().lower() for name in header]
        rows = []
        for number, cells in enumerate(reader, start=1):
            if not any(cell.strip() for cell in cells):
                continue
            values = {
                c: (cells[i].strip() if i < len(cells) else "") for i, c in enumerate(columns)
            }
            geom, error = None, None
            try:
                geom = _csv_geometry(values, epsg)
            except _RowError as exc:
                error = str(exc)
            rows.append(_RawRow(number, values, geom, error))
    return columns, rows


def _csv_geometry(values: Mapping[str, str], epsg: int | None) -> GEOSGeometry | None:
    crs = values.get("crs") or values.get("epsg")
    srid = _epsg_text(crs) if crs else epsg
    if values.get("wkt"):
        try:
            geom = GEOSGeometry(values["wkt"])
        except (GEOSException, GDALException, ValueError) as exc:
            raise _RowError("wkt", f"not a readable WKT geometry: {exc}") from None
        if geom.srid in (None, 0):
            if srid is None:
                raise _RowError("crs", "no CRS: add a crs column (e.g. EPSG:2056) or declare one")
            geom.srid = srid
        return geom
    for xs, ys, default in (
        ("x", "y", None),
        ("lon", "lat", 4326),
        ("longitude", "latitude", 4326),
    ):
        if values.get(xs) or values.get(ys):
            coords = []
            for name in (xs, ys):
                try:
                    coords.append(float(values.get(name) or "nan"))
                except ValueError:
                    raise _RowError(name, f"{values.get(name)!r} is not a number") from None
                if not math.isfinite(coords[-1]):
                    raise _RowError(name, f"{name} is empty or not finite")
            use = srid if srid is not None else default
            if use is None:
                raise _RowError(
                    "crs", "no CRS for x/y: add a crs column (e.g. EPSG:2056) or declare the EPSG"
                )
            return Point(*coords, srid=use)
    return None


def _read_ogr(path: Path, epsg: int | None, layer) -> tuple[list[str], list[_RawRow]]:
    try:
        source = DataSource(os.fspath(path))
    except GDALException as exc:
        raise ValidationError(f"not a readable GeoJSON/GeoPackage: {exc}") from exc
    if len(source) == 0:
        raise ValidationError("the file has no layer")
    if layer is None:
        if len(source) > 1:
            raise ValidationError(
                f"the file has {len(source)} layers {[lyr.name for lyr in source]}; name one"
            )
        layer = 0
    try:
        lyr = source[layer]
    except (IndexError, KeyError, GDALException):
        raise ValidationError(f"no layer {layer!r}") from None
    srs = lyr.srs
    if srs is not None and srs.srid is None and "undefined" in (srs.name or "").lower():
        srs = None  # GeoPackage's "Undefined geographic/Cartesian SRS" (srs_id 0 / -1)
    if srs is None and epsg is None:
        raise ValidationError(
            f"the layer {lyr.name!r} has no CRS; the coordinates cannot be placed on the site"
        )
    columns = [name.lower() for name in lyr.fields]
    rows = []
    for number, feature in enumerate(lyr, start=1):
        values = {}
        for index, name in enumerate(columns):
            values[name] = feature[index].value
        geom, error = None, None
        ogr = feature.geom
        if ogr is not None:
            try:
                if epsg is not None and srs is None:
                    geom = ogr.geos
                    geom.srid = epsg
                else:
                    if ogr.srs is None:
                        ogr.srs = srs
                    geom = ogr.geos
                    if geom.srid is None:
                        error = f"geometry: its CRS ({srs.name}) has no EPSG code; reproject it"
                        geom = None
            except (GDALException, GEOSException) as exc:
                error = f"geometry: unreadable: {exc}"
        rows.append(_RawRow(number, values, geom, error))
    return columns, rows


def _open(path: Path, epsg: int | None, layer) -> tuple[list[str], list[_RawRow]]:
    text = os.fspath(path)
    if "://" in text or text.startswith("/vsi"):
        raise ValidationError("only a local file can be read")
    if not path.is_file():
        raise ValidationError("no such file")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValidationError(
            f"unsupported file type {suffix!r}; use CSV (.csv), GeoJSON (.geojson) or "
            f"GeoPackage (.gpkg)"
        )
    limit = settings.ROCKRISK_MAX_INVENTORY_BYTES
    if path.stat().st_size > limit:
        raise ValidationError(
            f"{path.stat().st_size} bytes, above the limit of {limit} bytes "
            f"(ROCKRISK_MAX_INVENTORY_BYTES)"
        )
    if suffix == ".csv":
        return _read_csv(path, epsg)
    return _read_ogr(path, epsg, layer)


def _columns_check(kind: str, columns: Sequence[str], *, has_event: bool) -> list[str]:
    aliases = ALIASES[kind]
    known = {alias for names in aliases.values() for alias in names} | GEOMETRY_COLUMNS
    errors = []
    unknown = sorted(set(columns) - known)
    if unknown:
        errors.append(
            f"unknown columns {unknown}; the columns of {kind} are "
            f"{sorted(known - GEOMETRY_COLUMNS)} (and geometry: x/y, lon/lat, crs, wkt)"
        )
    present = {name for name, names in aliases.items() if any(a in columns for a in names)}
    missing = [" or ".join(group) for group in REQUIRED[kind] if not set(group) & present]
    if kind == "fragments" and not has_event and "event" not in present:
        missing.append("event (or choose the event the fragments belong to)")
    if missing:
        errors.append(f"missing required columns: {', '.join(missing)}")
    duplicated = sorted({c for c in columns if columns.count(c) > 1})
    if duplicated:
        errors.append(f"duplicated columns {duplicated}")
    return errors


def _get(raw: _RawRow, kind: str, name: str):
    for alias in ALIASES[kind][name]:
        value = raw.values.get(alias)
        if value not in (None, ""):
            return value.strip() if isinstance(value, str) else value
    return None


def _number(value, name: str, unit: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise _RowError(name, f"{value!r} is not a number ({unit})") from None
    if not math.isfinite(number):
        raise _RowError(name, f"{value!r} is not finite ({unit})")
    return number


def _unit_factor(raw: _RawRow, kind: str) -> float:
    unit = _get(raw, kind, "volume_unit")
    if unit is None:
        return 1.0
    factor = VOLUME_UNITS.get(str(unit).strip().lower())
    if factor is None:
        raise _RowError(
            "volume_unit",
            f"unknown volume unit {unit!r}; use m3 (or dm3, l, cm3, converted to m3)",
        )
    return factor


def _volume(value, name: str, factor: float) -> float:
    volume = _number(value, name, "m3") * factor
    if volume <= 0:
        raise _RowError(name, f"the volume must be > 0 m3, got {value}")
    return volume


def _date(value, name: str) -> tuple[dt.date, dt.date]:
    """(first, last) day: a date, an ISO date text, or a year (the whole year)."""
    if isinstance(value, dt.datetime):
        return value.date(), value.date()
    if isinstance(value, dt.date):
        return value, value
    text = str(value).strip()
    try:
        if len(text) == 4 and text.isdigit():
            year = int(text)
            return dt.date(year, 1, 1), dt.date(year, 12, 31)
        day = dt.date.fromisoformat(text[:10])
        return day, day
    except ValueError:
        raise _RowError(name, f"{value!r} is not a date (YYYY-MM-DD or YYYY)") from None


def _today() -> dt.date:
    return timezone.localdate()


def check_period(start: dt.date | None, end: dt.date | None, *, prefix: str = "observation"):
    """An observation period: ordered, not in the future, not before year 1000."""
    if start is None or end is None:
        return
    errors = {}
    if end < start:
        errors[f"{prefix}_end"] = f"{prefix}_end ({end}) is before {prefix}_start ({start})."
    if end > _today():
        errors[f"{prefix}_end"] = f"{prefix}_end ({end}) is in the future."
    if start < EARLIEST_DATE:
        errors[f"{prefix}_start"] = f"{prefix}_start ({start}) is before {EARLIEST_DATE}."
    if errors:
        raise ValidationError(errors)


def _row_geometry(site: Site, raw: _RawRow, kinds: Sequence[str]) -> GEOSGeometry | None:
    if raw.geom_error:
        name, _sep, message = raw.geom_error.partition(": ")
        raise _RowError(name, message)
    if raw.geom is None:
        return None
    try:
        return validators.site_geometry(site=site, geom=raw.geom, kinds=kinds, label="geometry")
    except ValidationError as exc:
        message = "; ".join(exc.messages).removeprefix("geometry: ")
        raise _RowError("geometry", message) from None


def _model_errors(instance, exclude: Iterable[str] = ()) -> list[str]:
    try:
        instance.full_clean(exclude=list(exclude))
    except ValidationError as exc:
        if hasattr(exc, "error_dict"):
            return [f"{k}: {m}" for k, items in exc.message_dict.items() for m in items]
        return list(exc.messages)
    return []


def _collect(row: PreviewRow, func, *args) -> Any:
    try:
        return func(*args)
    except _RowError as exc:
        row.errors.append(str(exc))
    except ValidationError as exc:
        row.errors.extend(exc.messages)
    return None


def _event_row(preview: Preview, raw: _RawRow, row: PreviewRow, seen: dict[str, int], existing):
    inventory, site = preview.inventory, preview.site
    errors = row.errors
    factor = _collect(row, _unit_factor, raw, "events")
    label = _get(raw, "events", "label")
    label = str(label).strip() if label is not None else f"event {raw.number}"
    if label in seen:
        errors.append(f"label: {label!r} is already used by {row.where.split()[0]} {seen[label]}")
    elif label in existing:
        errors.append(f"label: the inventory already has an event {label!r}")
    seen.setdefault(label, raw.number)
    volume = None
    raw_volume = _get(raw, "events", "volume_m3")
    if raw_volume is None:
        errors.append("volume_m3: no volume (m3)")
    elif factor is not None:
        volume = _collect(row, _volume, raw_volume, "volume_m3", factor)
    start = end = None
    if _get(raw, "events", "date") is not None:
        start, end = _collect(row, _date, _get(raw, "events", "date"), "date") or (None, None)
    elif _get(raw, "events", "date_start") is not None:
        first = _collect(row, _date, _get(raw, "events", "date_start"), "date_start")
        last = first
        if _get(raw, "events", "date_end") is not None:
            last = _collect(row, _date, _get(raw, "events", "date_end"), "date_end")
        if first and last:
            start, end = first[0], last[1]
            if end < start:
                errors.append(f"date_end: {last[1]} is before date_start ({first[0]})")
                start = end = None
    else:
        errors.append("date: no date (give date, or date_start and date_end)")
    if start is not None:
        if end > _today():
            name = "date" if _get(raw, "events", "date") is not None else "date_end"
            errors.append(f"{name}: {end} is in the future (today is {_today()})")
        elif end < inventory.observation_start or start > inventory.observation_end:
            errors.append(
                f"date: {start}..{end} is outside the inventory's observation period "
                f"({inventory.observation_start}..{inventory.observation_end})"
            )
    source = None
    source_name = _get(raw, "events", "source")
    if source_name is not None:
        source = SourceArea.objects.filter(site=site, name=str(source_name)).first()
        if source is None:
            errors.append(f"source: site {site.name!r} has no source area {source_name!r}")
    point = _collect(row, _row_geometry, site, raw, ("Point",))
    ibsd = None
    raw_ibsd = _get(raw, "events", "ibsd")
    if raw_ibsd is not None and factor is not None:
        ibsd = _collect(row, _ibsd, raw_ibsd, factor)
    row.values = {
        "label": label,
        "date_start": start,
        "date_end": end,
        "volume_m3": volume,
        "source": source.name if source else "",
        "source_point": point.wkt if point else "",
        "ibsd": ibsd,
    }
    if not errors:
        instance = InventoryEvent(
            inventory=inventory,
            label=label,
            date_start=start,
            date_end=end,
            volume_m3=volume,
            source=source,
            source_point=point,
            ibsd=ibsd,
            notes=str(_get(raw, "events", "notes") or ""),
        )
        errors.extend(_model_errors(instance, exclude=["inventory"]))
        row.instance = instance


def _ibsd(value, factor: float) -> list[float]:
    if isinstance(value, str) and value.startswith("["):
        try:
            items = json.loads(value)
        except json.JSONDecodeError:
            raise _RowError("ibsd", f"{value!r} is not a JSON list of volumes (m3)") from None
    elif isinstance(value, list | tuple):
        items = list(value)
    else:
        items = [p for p in str(value).replace(",", ";").split(";") if p.strip()]
    if not items:
        raise _RowError("ibsd", "an empty block list")
    return [_volume(item, "ibsd", factor) for item in items]


def _fragment_row(preview: Preview, raw: _RawRow, row: PreviewRow, events, event, law):
    site, errors = preview.site, row.errors
    coefficient, exponent = law
    target = event
    label = _get(raw, "fragments", "event")
    if label is not None:
        target = events.get(str(label).strip())
        if target is None:
            errors.append(f"event: the inventory has no event {label!r}")
    elif target is None:
        errors.append("event: no event label")
    factor = _collect(row, _unit_factor, raw, "fragments")
    geom = _collect(row, _row_geometry, site, raw, ("Point", "Polygon", "MultiPolygon"))
    if geom is None and not any(
        m.startswith(("geometry", "crs", "x", "y", "lon", "lat", "wkt")) for m in errors
    ):
        errors.append("geometry: no position (x/y, lon/lat, wkt or a feature geometry)")
    volume = area = None
    law_text = MEASURED
    raw_volume = _get(raw, "fragments", "volume_m3")
    raw_area = _get(raw, "fragments", "area_m2")
    if raw_area is not None:
        area = _collect(row, _number, raw_area, "area_m2", "m2")
        if area is not None and area <= 0:
            errors.append(f"area_m2: the area must be > 0 m2, got {raw_area}")
            area = None
    elif geom is not None and geom.geom_type != "Point":
        area = geom.area  # m2 in the site's projected CRS
    if raw_volume is not None:
        if factor is not None:
            volume = _collect(row, _volume, raw_volume, "volume_m3", factor)
    elif area is not None:
        volume = mf_fit.area_to_volume(area, coefficient, exponent)
        law_text = mf_fit.area_volume_law_text(coefficient, exponent)
    elif not any(m.startswith(("area_m2", "volume_m3")) for m in errors):
        errors.append("volume_m3: no volume (m3), area (m2) or polygon to derive it from")
    if geom is not None and geom.geom_type != "Point":
        geom = geom.point_on_surface
    row.values = {
        "event": target.label if target else label,
        "position": geom.wkt if geom else "",
        "volume_m3": volume,
        "measured_area_m2": area,
        "volume_law": law_text,
    }
    if not errors:
        instance = DepositFragment(
            event=target, geom=geom, volume_m3=volume, measured_area_m2=area, volume_law=law_text
        )
        errors.extend(_model_errors(instance))
        row.instance = instance


def _fence_row(preview: Preview, raw: _RawRow, row: PreviewRow, fences, classes):
    site, errors = preview.site, row.errors
    name = _get(raw, "fences", "fence")
    fence = fences.get(str(name)) if name is not None else None
    if name is None:
        errors.append("fence: no fence name")
    elif fence is None:
        errors.append(f"fence: site {site.name!r} has no fence {name!r}")
    days = {}
    for key in ("observation_start", "observation_end"):
        value = _get(raw, "fences", key)
        if value is None:
            errors.append(f"{key}: no date")
            continue
        parsed = _collect(row, _date, value, key)
        if parsed:
            days[key] = parsed[0] if key == "observation_start" else parsed[1]
    if len(days) == 2:
        try:
            check_period(days["observation_start"], days["observation_end"])
        except ValidationError as exc:
            errors.extend(f"{k}: {m}" for k, items in exc.message_dict.items() for m in items)
    blocks = None
    raw_blocks = _get(raw, "fences", "blocks")
    if raw_blocks is None:
        errors.append("blocks: no count")
    else:
        number = _collect(row, _number, raw_blocks, "blocks", "blocks")
        if number is not None:
            if number < 0 or number != int(number):
                errors.append(f"blocks: the count must be an integer >= 0, got {raw_blocks}")
            else:
                blocks = int(number)
    factor = _collect(row, _unit_factor, raw, "fences")
    volume_class = None
    class_label = _get(raw, "fences", "volume_class")
    if class_label is not None:
        volume_class = classes.get(str(class_label))
        if volume_class is None:
            errors.append(f"volume_class: site {site.name!r} has no volume class {class_label!r}")
    bounds = {}
    for key in ("volume_min_m3", "volume_max_m3"):
        value = _get(raw, "fences", key)
        if value is not None and factor is not None:
            number = _collect(row, _number, value, key, "m3")
            if number is not None:
                if number < 0:
                    errors.append(f"{key}: must be >= 0 m3, got {value}")
                bounds[key] = number * factor
    if class_label is not None and bounds:
        errors.append("volume_class: give a volume class or a volume range, not both")
    if "volume_max_m3" in bounds and "volume_min_m3" not in bounds:
        bounds["volume_min_m3"] = 0.0
    if len(bounds) == 2 and bounds["volume_max_m3"] <= bounds["volume_min_m3"]:
        errors.append("volume_max_m3: must be greater than volume_min_m3 (m3)")
    row.values = {
        "fence": name,
        "observation_start": days.get("observation_start"),
        "observation_end": days.get("observation_end"),
        "blocks": blocks,
        "volume_class": volume_class.label if volume_class else "",
        "volume_min_m3": bounds.get("volume_min_m3"),
        "volume_max_m3": bounds.get("volume_max_m3"),
    }
    if not errors:
        instance = FenceInterception(
            site=site,
            inventory=preview.inventory,
            fence=fence,
            observation_start=days["observation_start"],
            observation_end=days["observation_end"],
            blocks=blocks,
            volume_class=volume_class,
            volume_min_m3=bounds.get("volume_min_m3"),
            volume_max_m3=bounds.get("volume_max_m3"),
            notes=str(_get(raw, "fences", "notes") or ""),
        )
        errors.extend(_model_errors(instance))
        row.instance = instance


def inventory_preview(
    *,
    site: Site,
    inventory: Inventory,
    path: str | Path,
    kind: str,
    epsg: int | None = None,
    event: InventoryEvent | None = None,
    area_volume_law: tuple[float, float] = DEFAULT_AREA_VOLUME_LAW,
    layer: str | int | None = None,
) -> Preview:
    """Read ``path`` as ``kind`` ("events", "fragments", "fences") into ``inventory``; validate
    every row; write nothing.

    ``epsg``: the CRS of a CSV's x/y (or of a layer without one) when the file does not say.
    ``event``: the event deposit fragments belong to when the file has no ``event`` column.
    ``area_volume_law``: (c, e) of V = c * A^e (A m2, V m3) for fragments given by area.
    """
    if kind not in KINDS:
        raise ValidationError(f"unknown kind {kind!r}; use one of {', '.join(KINDS)}")
    if inventory.site_id != site.pk:
        raise ValidationError(f"inventory {inventory} belongs to another site")
    if event is not None and event.inventory_id != inventory.pk:
        raise ValidationError(f"event {event} belongs to another inventory")
    path = Path(path)
    preview = Preview(site=site, inventory=inventory, kind=kind, filename=path.name)
    try:
        columns, raws = _open(path, epsg, layer)
    except ValidationError as exc:
        preview.file_errors.extend(exc.messages)
        return preview
    preview.columns = columns
    preview.file_errors.extend(_columns_check(kind, columns, has_event=event is not None))
    if not raws:
        preview.file_errors.append("the file has no rows")
    where = "row" if path.suffix.lower() == ".csv" else "feature"
    seen: dict[str, int] = {}
    existing = set(inventory.events.values_list("label", flat=True)) if inventory.pk else set()
    events = {e.label: e for e in inventory.events.all()} if inventory.pk else {}
    fences = {f.name: f for f in Fence.objects.filter(site=site)}
    classes = {c.label: c for c in VolumeClass.objects.filter(site=site)}
    for raw in raws:
        row = PreviewRow(number=raw.number, where=f"{where} {raw.number}")
        if kind == "events":
            _event_row(preview, raw, row, seen, existing)
        elif kind == "fragments":
            _fragment_row(preview, raw, row, events, event, area_volume_law)
        else:
            _fence_row(preview, raw, row, fences, classes)
        preview.rows.append(row)
    return preview


@transaction.atomic
def inventory_accept(*, preview: Preview, accept_valid_rows: bool = False, user=None) -> list:
    """Store a preview's rows in one transaction and mark the inventory accepted, the site stale.

    A file with errors stores nothing unless ``accept_valid_rows`` (then only the valid rows);
    a file-level error (columns, CRS, unreadable) always refuses.
    """
    if preview.file_errors:
        raise ValidationError(preview.errors)
    if preview.invalid_rows and not accept_valid_rows:
        raise ValidationError(
            [f"{len(preview.invalid_rows)} rows have errors; nothing was stored."] + preview.errors
        )
    rows = preview.valid_rows
    if not rows:
        raise ValidationError(f"{preview.filename}: no valid rows to store.")
    inventory = Inventory.objects.select_for_update().get(pk=preview.inventory.pk)
    saved = []
    for row in rows:
        instance = row.instance
        if isinstance(instance, InventoryEvent):
            instance.inventory = inventory
        try:
            saved.append(services._save(instance))
        except ValidationError as exc:  # changed since the preview (e.g. a label taken)
            raise ValidationError(
                [f"{preview.filename}: {row.where}: {m}" for m in exc.messages]
            ) from exc
    inventory.accepted = True
    inventory.accepted_at = timezone.now()
    inventory.accepted_by = user if getattr(user, "is_authenticated", False) else None
    inventory.save(update_fields=["accepted", "accepted_at", "accepted_by"])
    preview.inventory.accepted = True
    _mark_stale(
        preview.site, f"inventory {inventory.name!r} accepted ({len(saved)} {preview.kind})"
    )
    return saved


@transaction.atomic
def inventory_create(
    *,
    site: Site,
    name: str,
    observation_start: dt.date,
    observation_end: dt.date,
    notes: str = "",
) -> Inventory:
    """An empty inventory of ``site`` over its observation period (dates, inclusive)."""
    inventory = Inventory(
        site=site,
        name=name,
        observation_start=observation_start,
        observation_end=observation_end,
        notes=notes,
    )
    return services._save(inventory)


# --------------------------------------------------------------------------------------------
# Magnitude-frequency fits
# --------------------------------------------------------------------------------------------


def fit_sample(inventories: Sequence[Inventory]) -> list[tuple[float, float]]:
    """[(volume m3, observation years)] of the events of ``inventories`` and of their fence
    counts that have a volume (each block one event of the range's representative volume,
    over the count's own period; ``risk.mf_fit``)."""
    sample = []
    for inventory in inventories:
        years = inventory.observation_years
        sample.extend((e.volume_m3, years) for e in inventory.events.all())
        for count in inventory.fence_interceptions.select_related("volume_class"):
            bounds = count.volume_range()
            if bounds is None or count.blocks == 0:
                continue
            volume = mf_fit.representative_volume(*bounds)
            sample.extend([(volume, count.observation_years)] * count.blocks)
    return sample


@transaction.atomic
def mf_fit_create(
    *,
    site: Site,
    inventories: Sequence[Inventory],
    v_min: float | None = None,
    v_floor: float | None = None,
    user=None,
) -> MagnitudeFrequencyFit:
    """Fit N(>V) = a V^-b to the accepted ``inventories`` of ``site`` and derive N_i per volume
    class. Stores a MagnitudeFrequencyFit; nothing else changes until ``mf_fit_accept``.

    ``v_min``: completeness volume (m3); default Clauset's KS choice. ``v_floor``: where a
    class starting at 0 m3 starts for the law (m3); default a decade below its upper bound.
    """
    inventories = list(inventories)
    if not inventories:
        raise ValidationError("Choose at least one inventory to fit.")
    for inventory in inventories:
        if inventory.site_id != site.pk:
            raise ValidationError(f"Inventory {inventory} belongs to another site.")
        if not inventory.accepted:
            raise ValidationError(f"Inventory {inventory} has not been accepted.")
    sample = fit_sample(inventories)
    if len(sample) < 2:
        raise ValidationError(
            f"The inventories have {len(sample)} events with a volume; at least 2 are needed."
        )
    volumes = [v for v, _y in sample]
    years = [y for _v, y in sample]
    try:
        fit = mf_fit.fit_power_law(volumes, years, v_min=v_min)
    except mf_fit.FitError as exc:
        raise ValidationError(f"The power law cannot be fitted: {exc}.") from exc
    try:
        ls_a, ls_b = mf_fit.fit_log_log_least_squares(volumes, years, v_min=fit.v_min)
    except mf_fit.FitError:
        ls_a = ls_b = None
    classes = list(site.volume_classes.order_by("order"))
    bounds = [(c.lower_m3, c.upper_m3) for c in classes]
    note = [f"{fit.n} of {fit.n_total} events >= V_min = {fit.v_min:g} m3."]
    frequencies = []
    if classes:
        if v_floor is None:
            v_floor = mf_fit.default_v_floor(bounds)
        if v_floor is not None:
            note.append(f"Classes from 0 m3 start at {v_floor:g} m3 for the law.")
        below = [c.label for c in classes if c.upper_m3 is not None and c.upper_m3 <= fit.v_min]
        if below:
            note.append(f"Classes {below} lie below V_min: extrapolated.")
        values = mf_fit.class_frequencies(fit.a, fit.b, bounds, v_floor=v_floor)
        frequencies = [
            {
                "volume_class": c.pk,
                "label": c.label,
                "lower_m3": c.lower_m3,
                "upper_m3": c.upper_m3,
                "annual_frequency": value,
            }
            for c, value in zip(classes, values, strict=True)
        ]
    record = MagnitudeFrequencyFit(
        site=site,
        a=fit.a,
        b=fit.b,
        b_standard_error=fit.b_standard_error,
        v_min_m3=fit.v_min,
        n_events=fit.n,
        n_events_total=fit.n_total,
        observation_years=max(i.observation_years for i in inventories),
        ls_a=ls_a,
        ls_b=ls_b,
        volumes=[[v, y] for v, y in sample],
        class_frequencies=frequencies,
        note=" ".join(note),
        created_by=user if getattr(user, "is_authenticated", False) else None,
    )
    services._save(record)
    record.inventories.set(inventories)
    return record


@transaction.atomic
def mf_fit_accept(*, fit: MagnitudeFrequencyFit, user=None) -> MagnitudeFrequencyTable:
    """A new, active magnitude-frequency table version from the fit's N_i; marks the site stale.

    Refused when the fit was already accepted or the site's volume classes changed since.
    """
    fit = MagnitudeFrequencyFit.objects.select_for_update().get(pk=fit.pk)
    if fit.accepted_table_id is not None:
        raise ValidationError(f"This fit was already accepted as {fit.accepted_table}.")
    current = {c.pk: (c.lower_m3, c.upper_m3) for c in fit.site.volume_classes.all()}
    fitted = {r["volume_class"]: (r["lower_m3"], r["upper_m3"]) for r in fit.class_frequencies}
    if not fitted or current != fitted:
        raise ValidationError(
            "The site's volume classes changed since this fit; fit the inventories again."
        )
    table = services.mf_table_create(
        site=fit.site,
        frequencies={r["volume_class"]: r["annual_frequency"] for r in fit.class_frequencies},
        note=f"From magnitude-frequency fit {fit.pk}: N(>V) = {fit.a:.4g} V^-{fit.b:.4f} "
        f"(SE of b {fit.b_standard_error:.4f}, {fit.n_events} events >= {fit.v_min_m3:g} m3).",
        user=user if getattr(user, "is_authenticated", False) else None,
        activate=True,
    )
    fit.accepted_table = table
    fit.save(update_fields=["accepted_table"])
    _mark_stale(fit.site, f"magnitude-frequency fit {fit.pk} accepted as v{table.version}")
    return table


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
