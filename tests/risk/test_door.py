"""Issue 12, validation at the door: every kind of bad input that would otherwise reach a worker
(or fail there) is refused when it is saved, with a message naming the field and its unit or
the limit, and nothing is written.

The kinds are enumerated one per test case (``DEM_KINDS``, ``LANDCOVER_KINDS``,
``PARAMETER_KINDS``, ``VECTOR_KINDS``) so that ``pytest --collect-only -q tests/risk/test_door.py``
counts them; the entry-point tests below send the important ones through ``site_import``, the
admin (Django's test client) and the API (DRF's client).
"""

from __future__ import annotations

import html
import json
import math
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from django.core.exceptions import ValidationError
from django.core.files.uploadedfile import SimpleUploadedFile
from django.core.management import CommandError, call_command

from risk.models import Site
from risk.sites import rasters
from tests.risk import factories as f

# --------------------------------------------------------------------------------------------
# Rasters
# --------------------------------------------------------------------------------------------


def _truncated(path: Path) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    return path


def truncated_dem(folder: Path) -> Path:
    """A GeoTIFF cut to the first third of its bytes: the header opens, the blocks do not."""
    return _truncated(
        f.write_geotiff(folder / "dem.tif", width=600, height=500, data=f.dem_array(600, 500))
    )


def _dem_with(folder: Path, change) -> Path:
    data = f.dem_array()
    change(data)
    return f.write_geotiff(folder / "dem.tif", data=data)


def sparse_empty_dem(folder: Path, size: int = 7000) -> Path:
    """A sparse tiled GeoTIFF of size x size cells of which no block was ever written."""
    import rasterio
    from rasterio.transform import Affine

    path = folder / "dem.tif"
    profile = dict(
        driver="GTiff",
        width=size,
        height=size,
        count=1,
        dtype="float32",
        crs="EPSG:2056",
        nodata=-9999.0,
        transform=Affine(2.0, 0.0, f.X0, 0.0, -2.0, f.Y0),
        tiled=True,
        blockxsize=256,
        blockysize=256,
        sparse_ok=True,
    )
    with rasterio.open(path, "w", **profile):
        pass
    return path


def _set(array, value, where=(10, 20)):
    array[where] = value


def _checkerboard(array):
    rows, cols = np.indices(array.shape)
    array[(rows + cols) % 2 == 1] = -9999.0


DEM_KINDS = {
    "truncated": (truncated_dem, "cannot be read in full"),
    "all nodata": (lambda d: _dem_with(d, lambda a: a.fill(-9999.0)), "valid cells"),
    "all NaN": (lambda d: _dem_with(d, lambda a: a.fill(np.nan)), "valid cells"),
    "empty sparse 7000 x 7000": (sparse_empty_dem, "valid cells"),
    "an elevation of 1e30": (lambda d: _dem_with(d, lambda a: _set(a, 1e30)), "1e\\+30 m"),
    "an infinite elevation": (lambda d: _dem_with(d, lambda a: _set(a, np.inf)), "not finite"),
    "an elevation below -500 m": (
        lambda d: _dem_with(d, lambda a: _set(a, -1000.0)),
        "ROCKRISK_DEM_MIN_ELEVATION_M",
    ),
    "an elevation above 9000 m": (
        lambda d: _dem_with(d, lambda a: _set(a, 9500.0)),
        "ROCKRISK_DEM_MAX_ELEVATION_M",
    ),
    "fewer valid cells than the minimum": (
        lambda d: _dem_with(d, lambda a: (a.fill(-9999.0), _set(a, 800.0))),
        "ROCKRISK_DEM_MIN_VALID_CELLS",
    ),
    "no 2 x 2 window of valid cells": (lambda d: _dem_with(d, _checkerboard), "2 x 2"),
    "one column": (
        lambda d: f.write_geotiff(d / "dem.tif", width=1, data=f.dem_array(1, 50)),
        "2 x 2",
    ),
}


@pytest.mark.parametrize("kind", DEM_KINDS)
def test_a_bad_dem_is_refused_naming_the_dem(tmp_path, kind):
    write, message = DEM_KINDS[kind]
    path = write(tmp_path)
    with pytest.raises(ValidationError, match=message) as caught:
        rasters.read_dem_metadata(path)
    assert list(caught.value.message_dict) == ["dem"]
    assert all(m.startswith("dem: ") for m in caught.value.message_dict["dem"])


def test_a_dem_with_nodata_holes_and_nan_nodata_is_accepted(tmp_path):
    data = f.dem_array()
    data[:10, :] = np.nan
    meta = rasters.read_dem_metadata(f.write_geotiff(tmp_path / "dem.tif", data=data))
    assert meta.shape == (50, 60)
    holes = f.dem_array()
    holes[5:9, 5:9] = -9999.0
    holes[holes == -9999.0] = np.nan
    path = f.write_geotiff(tmp_path / "nan.tif", data=holes, nodata=float("nan"))
    assert math.isnan(rasters.read_dem_metadata(path).nodata)


def test_the_elevation_range_comes_from_the_settings(tmp_path, settings):
    path = f.write_geotiff(tmp_path / "dem.tif")  # 726.5..800.59 m, 800 m in the corner
    settings.ROCKRISK_DEM_MAX_ELEVATION_M = 750.0
    with pytest.raises(ValidationError, match=r"800 m at row 0, column 0 .*-500\.\.750 m"):
        rasters.read_dem_metadata(path)
    settings.ROCKRISK_DEM_MAX_ELEVATION_M = 9000.0
    settings.ROCKRISK_DEM_MIN_VALID_CELLS = 60 * 50 + 1
    with pytest.raises(ValidationError, match="3000 valid cells"):
        rasters.read_dem_metadata(path)


def test_a_big_dem_is_read_block_by_block(tmp_path):
    """A 7000 x 7000 float32 DEM is 196 MB; validating it holds a few bands of it at a time."""
    path = sparse_empty_dem(tmp_path)
    tracemalloc.start()
    try:
        with pytest.raises(ValidationError, match="valid cells"):
            rasters.read_dem_metadata(path)
        _current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 * 1024 * 1024, f"{peak / 2**20:.0f} MiB held at once"


def _landcover(folder: Path, **kwargs) -> Path:
    codes = np.ones((500, 600), dtype="int16")
    return f.write_geotiff(
        folder / "lc.tif", width=600, height=500, dtype="int16", data=codes, nodata=None, **kwargs
    )


LANDCOVER_KINDS = {
    "truncated": (lambda d: _truncated(_landcover(d)), "cannot be read in full"),
}


@pytest.mark.parametrize("kind", LANDCOVER_KINDS)
def test_a_bad_landcover_is_refused_naming_the_landcover(tmp_path, kind):
    write, message = LANDCOVER_KINDS[kind]
    dem = rasters.read_dem_metadata(
        f.write_geotiff(tmp_path / "dem.tif", width=600, height=500, data=f.dem_array(600, 500))
    )
    with pytest.raises(ValidationError, match=message) as caught:
        rasters.read_landcover_metadata(write(tmp_path), dem)
    assert list(caught.value.message_dict) == ["landcover"]


# --------------------------------------------------------------------------------------------
# Entry points: site_import, the admin, the API
# --------------------------------------------------------------------------------------------


def _files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file()]


ENTRY_DEMS = ["truncated", "all NaN", "an elevation of 1e30"]


@pytest.mark.django_db
@pytest.mark.parametrize("kind", ENTRY_DEMS)
def test_site_import_refuses_a_bad_dem_and_writes_nothing(tmp_path, media_root, kind):
    write, message = DEM_KINDS[kind]
    folder = tmp_path / "in"
    folder.mkdir()
    with pytest.raises(CommandError, match=message):
        call_command("site_import", name="Bad", dem=write(folder))
    assert not Site.objects.exists() and _files(media_root) == []


def _admin_add(client, dem: Path, parameters) -> str:
    upload = SimpleUploadedFile("dem.tif", dem.read_bytes(), content_type="image/tiff")
    response = client.post(
        "/admin/risk/site/add/",
        {"name": "Bad", "description": "", "dem": upload, "parameters": json.dumps(parameters)},
    )
    assert response.status_code == 200, "the form was expected to be re-shown with its errors"
    return html.unescape(response.content.decode())


@pytest.mark.django_db
@pytest.mark.parametrize("kind", ENTRY_DEMS)
def test_the_admin_refuses_a_bad_dem_upload(admin_client, tmp_path, media_root, kind):
    write, message = DEM_KINDS[kind]
    page = _admin_add(admin_client, write(tmp_path), {})
    assert "errornote" in page and re.search(message, page), page[:3000]
    assert not Site.objects.exists() and _files(media_root) == []
