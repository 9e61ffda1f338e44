"""Checks of the rasters a site is built on (the DEM and an optional land cover).

Only a saved, server-side path is opened (never a URL or a GDAL virtual file system), and its
size is checked before GDAL reads it (``risk.core.files``): Django's upload settings do not cap
a file's size. Limits: ``settings.ROCKRISK_MAX_RASTER_BYTES`` (bytes) and
``settings.ROCKRISK_MAX_RASTER_PIXELS``.

Every block is then read, a band of block rows at a time (never the whole raster): a file
that does not read in full (truncated, corrupt) is refused here rather than on a worker, and
so is a DEM without enough valid cells or with an elevation outside
``ROCKRISK_DEM_MIN_ELEVATION_M``..``ROCKRISK_DEM_MAX_ELEVATION_M`` (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from django.conf import settings
from django.contrib.gis.geos import Polygon
from django.core.exceptions import ValidationError

from risk.core.files import local_file

#: Relative tolerance for "square pixels" and "same grid".
GRID_TOLERANCE = 1e-6
#: Pixels read at once when every block of a raster is checked (about 8 MB of float32).
READ_PIXELS = 2_000_000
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


def _bands(src, field: str):
    """(first row, array) of band 1 in windows of whole block rows, READ_PIXELS at most
    (or one block row), top to bottom; a block that does not read is a ``ValidationError``."""
    from rasterio.errors import RasterioIOError
    from rasterio.windows import Window

    block_rows = max(1, int(src.block_shapes[0][0]))
    rows = max(block_rows, READ_PIXELS // max(1, src.width) // block_rows * block_rows)
    for row in range(0, src.height, rows):
        height = min(rows, src.height - row)
        try:
            yield row, src.read(1, window=Window(0, row, src.width, height))
        except RasterioIOError:
            raise ValidationError(
                {
                    field: f"{field}: the file cannot be read in full (rows {row}.."
                    f"{row + height - 1} do not read: truncated or corrupt?); upload the whole "
                    f"GeoTIFF."
                }
            ) from None


def _first_cell(mask, row0: int) -> tuple[int, int]:
    row, column = (int(i) for i in np.argwhere(mask)[0])
    return row0 + row, column


def _check_elevations(src, field: str) -> None:
    """Every block of a DEM read; its valid cells (neither nodata nor NaN) finite, in the
    plausible range (m), at least ROCKRISK_DEM_MIN_VALID_CELLS of them and some 2 x 2 window
    of them (the four corners a bilinear height needs)."""
    low = float(settings.ROCKRISK_DEM_MIN_ELEVATION_M)
    high = float(settings.ROCKRISK_DEM_MAX_ELEVATION_M)
    nodata = src.nodata
    floating = np.issubdtype(np.dtype(src.dtypes[0]), np.floating)
    count = 0
    windows = 0
    last_row = None  # the valid cells of the previous band's last row
    for row0, data in _bands(src, field):
        valid = ~np.isnan(data) if floating else np.ones(data.shape, dtype=bool)
        if nodata is not None and not math.isnan(nodata):
            valid &= data != nodata
        values = data[valid]
        if values.size:
            bad = ~np.isfinite(data) & valid if floating else None
            if bad is not None and bad.any():
                row, column = _first_cell(bad, row0)
                raise ValidationError(
                    {
                        field: f"{field}: the elevation at row {row}, column {column} is not "
                        f"finite ({data[row - row0, column]}); give such cells the nodata value "
                        f"({nodata})."
                    }
                )
            if values.min() < low or values.max() > high:
                outside = ((data < low) | (data > high)) & valid
                row, column = _first_cell(outside, row0)
                raise ValidationError(
                    {
                        field: f"{field}: an elevation of {float(data[row - row0, column]):g} m "
                        f"at row {row}, column {column} is outside the plausible range "
                        f"{low:g}..{high:g} m (ROCKRISK_DEM_MIN_ELEVATION_M, "
                        f"ROCKRISK_DEM_MAX_ELEVATION_M): are the heights in metres, is the "
                        f"nodata value ({nodata}) the one the file uses?"
                    }
                )
        count += int(values.size)
        stacked = valid if last_row is None else np.vstack([last_row, valid])
        windows += int(
            np.count_nonzero(
                stacked[:-1, :-1] & stacked[1:, :-1] & stacked[:-1, 1:] & stacked[1:, 1:]
            )
        )
        last_row = valid[-1:]
    minimum = int(settings.ROCKRISK_DEM_MIN_VALID_CELLS)
    if count < minimum:
        raise ValidationError(
            {
                field: f"{field}: {count} valid cell{'' if count == 1 else 's'} (neither nodata "
                f"({nodata}) nor NaN) of {src.width * src.height}; at least {minimum} are "
                f"required (ROCKRISK_DEM_MIN_VALID_CELLS)."
            }
        )
    if windows == 0:
        raise ValidationError(
            {
                field: f"{field}: no 2 x 2 window of valid cells: a block finds the ground only "
                f"between four valid cell centres (bilinear heights)."
            }
        )


def _check_readable(src, field: str) -> None:
    for _row, _data in _bands(src, field):
        pass


def read_dem_metadata(path, *, values: bool = True) -> DemMetadata:
    """Validate a DEM GeoTIFF at a saved local ``path`` and return its grid and CRS.

    Requires: GTiff driver, one band, a projected CRS in metres with an EPSG code, north-up
    without rotation or shear, square pixels, a nodata value, pixel count and file size within
    the settings' limits. With ``values`` (the default) every block is read: the file must read
    in full, its valid cells be finite elevations within ``ROCKRISK_DEM_MIN_ELEVATION_M`` ..
    ``ROCKRISK_DEM_MAX_ELEVATION_M`` (m), at least ``ROCKRISK_DEM_MIN_VALID_CELLS`` of them
    with some 2 x 2 window; ``values=False`` reads the header only (a copy of a checked DEM).
    Raises ``ValidationError`` (field ``dem``) naming what is wrong.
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
        if values:
            _check_elevations(src, field)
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
    """Validate a land-cover GeoTIFF: one integer band on exactly the DEM's grid and CRS,
    readable in full (every block is read)."""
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
        _check_readable(src, field)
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
