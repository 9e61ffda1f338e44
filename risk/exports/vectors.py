"""GeoPackage and GeoJSON files through pyogrio (GDAL's OGR drivers; pure, no Django).

pyogrio's wheel carries its own GDAL: it is imported inside :func:`vector_bytes`, so only a
process that writes a vector export loads it (docs/adr/0005: GeoDjango and rasterio share the
other one).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["DRIVERS", "vector_bytes"]

#: format -> (OGR driver, file suffix, layer creation options)
DRIVERS = {
    "gpkg": ("GPKG", ".gpkg", {}),
    # RFC 7946: WGS84 lon/lat, no crs member; 7 decimals (about 1 cm)
    "geojson": ("GeoJSON", ".geojson", {"RFC7946": "YES", "COORDINATE_PRECISION": "7"}),
}


def vector_bytes(
    fmt: str,
    *,
    layer: str,
    geometries_wkb: Sequence[bytes],
    geometry_type: str,
    epsg: int,
    fields: Mapping[str, Sequence],
    metadata: Mapping[str, str] | None = None,
    workdir: str | Path | None = None,
) -> bytes:
    """The bytes of a one-layer vector file.

    Parameters
    ----------
    fmt : {"gpkg", "geojson"}
    layer : str
        Layer name (a constant of the caller).
    geometries_wkb : sequence of bytes
        One WKB geometry per feature, in EPSG ``epsg`` (m for a projected CRS; lon, lat for
        4326, which GeoJSON requires).
    geometry_type : str
        OGR geometry type name ("LineString", "Point", ...).
    fields : mapping of column name to a sequence of one value per feature
        Floats, ints or strings; None is a null.
    metadata : mapping, optional
        Layer metadata (GeoPackage: ``gpkg_metadata``; e.g. every column's unit).
    workdir : path, optional
        The folder of the file written on the way (removed before returning): the instance's
        scratch folder (``risk.core.scratch``) rather than the system temp folder.
    """
    from pyogrio.raw import write

    driver, suffix, options = DRIVERS[fmt]
    if fmt == "geojson" and epsg != 4326:
        raise ValueError(f"GeoJSON is EPSG:4326 (RFC 7946), got EPSG:{epsg}")
    names = list(fields)
    arrays = [_column(fields[name]) for name in names]
    with tempfile.TemporaryDirectory(prefix="rockrisk-export-", dir=workdir) as folder:
        path = Path(folder) / f"{layer}{suffix}"
        write(
            str(path),
            np.array(list(geometries_wkb), dtype=object),
            arrays,
            names,
            driver=driver,
            layer=layer,
            crs=f"EPSG:{epsg}",
            geometry_type=geometry_type,
            layer_metadata=dict(metadata or {}) if fmt == "gpkg" else None,
            **options,
        )
        return path.read_bytes()


def _column(values: Sequence) -> np.ndarray:
    """A numpy column of one OGR type: float64 (None -> NaN, written as null), int64, or
    object strings."""
    values = list(values)
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool | int) for v in present) and len(present) == len(values):
        return np.array(values, dtype=np.int64)
    if present and all(isinstance(v, int | float) for v in present):
        return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    return np.array(["" if v is None else str(v) for v in values], dtype=object)
