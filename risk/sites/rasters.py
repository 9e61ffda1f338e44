"""Checks of the rasters a site is built on (the DEM and an optional land cover).

Only a saved, server-side path is opened (never a URL or a GDAL virtual file system), and its
size is checked before GDAL reads it (``risk.core.files``): Django's upload settings do not cap
a file's size. Limits: ``settings.ROCKRISK_MAX_RASTER_BYTES`` (bytes) and
``settings.ROCKRISK_MAX_RASTER_PIXELS``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from django.conf import settings
from django.contrib.gis.geos import Polygon
from django.core.exceptions import ValidationError

from risk.core.files import local_file

#: Relative tolerance for "square pixels" and "same grid".
GRID_TOLERANCE = 1e-6
_METRE_NAMES = {"metre", "meter", "metres", "meters", "m"}


@dataclass(frozen=True)
class DemMetadata:
    """What a site keeps of its DEM."""

    srid: int  # EPSG code of the projected CRS (metres)
    transform: tuple[float, float, float, float, float, float]  # GDAL geotransform (m)
    width: int  # columns (pixels)
    height: int  # rows (pixels)
    cell_size: float  # m
    nodata: float
    extent: Polygon  # the footprint, in ``srid`` (m)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns), as numpy."""
        return (self.height, self.width)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) in m."""
        return self.extent.extent


@dataclass(frozen=True)
class LandcoverMetadata:
    dtype: str
    nodata: float | None
    codes_hint: str = "integer material codes"


def raster_file(path, field: str) -> Path:
    """``path`` once it is a saved local file within ``ROCKRISK_MAX_RASTER_BYTES``; else a
    ``ValidationError`` of ``field``."""
    try:
        return local_file(
            path,
            max_bytes=settings.ROCKRISK_MAX_RASTER_BYTES,
            limit_setting="ROCKRISK_MAX_RASTER_BYTES",
        )
    except ValidationError as exc:
        raise ValidationError({field: f"{field}: {exc.messages[0]}."}) from None


def _open(path: Path, field: str):
    import rasterio
    from rasterio.errors import RasterioIOError

    try:
        return rasterio.open(path)
    except RasterioIOError as exc:
        raise ValidationError({field: f"{field}: not a readable raster: {exc}"}) from exc


def _check_common(src, field: str) -> None:
    if src.driver != "GTiff":
        raise ValidationError({field: f"{field}: a GeoTIFF is required, got a {src.driver} file."})
    if src.count != 1:
        raise ValidationError({field: f"{field}: one band is required, the file has {src.count}."})
    max_pixels = settings.ROCKRISK_MAX_RASTER_PIXELS
    pixels = src.width * src.height
    if pixels > max_pixels:
        raise ValidationError(
            {
                field: f"{field}: {src.width} x {src.height} = {pixels} pixels, above the limit of "
                f"{max_pixels} pixels (ROCKRISK_MAX_RASTER_PIXELS)."
            }
        )


def read_dem_metadata(path) -> DemMetadata:
    """Validate a DEM GeoTIFF at a saved local ``path`` and return its grid and CRS.

    Requires: GTiff driver, one band, a projected CRS in metres with an EPSG code, north-up
    without rotation or shear, square pixels, a nodata value, pixel count and file size within
    the settings' limits. Raises ``ValidationError`` (field ``dem``) naming what is wrong.
    """
    field = "dem"
    file_path = raster_file(path, field)
    with _open(file_path, field) as src:
        _check_common(src, field)
        crs = src.crs
        if crs is None:
            raise ValidationError(
                {field: "dem: the GeoTIFF has no CRS; a projected CRS in metres is required."}
            )
        if crs.is_geographic or not crs.is_projected:
            raise ValidationError(
                {
                    field: f"dem: the CRS {crs.to_string()} is geographic (degrees); a projected "
                    f"CRS "
                    f"in metres is required."
                }
            )
        units, factor = crs.linear_units_factor
        if units.lower() not in _METRE_NAMES or not math.isclose(factor, 1.0, rel_tol=1e-9):
            raise ValidationError(
                {
                    field: f"dem: the CRS's linear unit is {units!r} ({factor} m); metres are "
                    f"required."
                }
            )
        srid = crs.to_epsg()
        if srid is None:
            srid = crs.to_epsg(confidence_threshold=70)
        if srid is None:
            raise ValidationError(
                {
                    field: f"dem: the CRS {crs.to_wkt()[:80]}... has no EPSG code; reproject "
                    f"the DEM "
                    f"to an EPSG CRS (e.g. with gdalwarp -t_srs EPSG:xxxx)."
                }
            )
        t = src.transform
        if t.b != 0 or t.d != 0:
            raise ValidationError(
                {
                    field: f"dem: the grid is rotated or sheared (coefficients {t.b}, {t.d}); a "
                    f"north-up grid is required (gdalwarp fixes this)."
                }
            )
        if t.a <= 0 or t.e >= 0:
            raise ValidationError(
                {
                    field: f"dem: the grid must be north-up with row 0 at the north edge (pixel "
                    f"width {t.a} m > 0, pixel height {t.e} m < 0)."
                }
            )
        if not math.isclose(t.a, -t.e, rel_tol=GRID_TOLERANCE):
            raise ValidationError(
                {
                    field: f"dem: the pixels are not square ({t.a} m x {-t.e} m); resample to "
                    f"square "
                    f"cells."
                }
            )
        if src.nodata is None:
            raise ValidationError(
                {field: "dem: no nodata value is set; set one (gdal_edit.py -a_nodata -9999)."}
            )
        xmin, ymin, xmax, ymax = src.bounds
        extent = Polygon.from_bbox((xmin, ymin, xmax, ymax))
        extent.srid = int(srid)
        return DemMetadata(
            srid=int(srid),
            transform=tuple(float(c) for c in t.to_gdal()),
            width=int(src.width),
            height=int(src.height),
            cell_size=float(t.a),
            nodata=float(src.nodata),
            extent=extent,
        )


def read_landcover_metadata(path, dem: DemMetadata) -> LandcoverMetadata:
    """Validate a land-cover GeoTIFF: one integer band on exactly the DEM's grid and CRS."""
    import numpy as np

    field = "landcover"
    file_path = raster_file(path, field)
    with _open(file_path, field) as src:
        _check_common(src, field)
        dtype = np.dtype(src.dtypes[0])
        if not np.issubdtype(dtype, np.integer):
            raise ValidationError(
                {field: f"landcover: the band is {dtype}; integer material codes are required."}
            )
        if src.crs is None or src.crs.to_epsg() != dem.srid:
            found = src.crs.to_string() if src.crs else "none"
            raise ValidationError(
                {field: f"landcover: its CRS ({found}) differs from the DEM's EPSG:{dem.srid}."}
            )
        if (src.height, src.width) != dem.shape:
            raise ValidationError(
                {
                    field: f"landcover: {src.width} x {src.height} pixels, the DEM has "
                    f"{dem.width} x "
                    f"{dem.height}; the same grid is required."
                }
            )
        # absolute tolerance, a thousandth of a cell: coordinates are large numbers (m)
        tolerance = 1e-3 * dem.cell_size
        if any(
            not math.isclose(a, b, rel_tol=0.0, abs_tol=tolerance)
            for a, b in zip(src.transform.to_gdal(), dem.transform, strict=True)
        ):
            raise ValidationError(
                {
                    field: f"landcover: its geotransform {tuple(src.transform.to_gdal())} "
                    f"differs from "
                    f"the DEM's {dem.transform}; the same grid is required (m)."
                }
            )
        return LandcoverMetadata(dtype=str(dtype), nodata=src.nodata)


def landcover_classes(path) -> list[int]:
    """The land-cover codes present in a (checked) land-cover GeoTIFF, sorted; its nodata
    value is not a class."""
    import numpy as np

    field = "landcover"
    file_path = raster_file(path, field)
    with _open(file_path, field) as src:
        band = src.read(1)
        codes = np.unique(band)
        if src.nodata is not None:
            codes = codes[codes != src.nodata]
    return [int(c) for c in codes]
