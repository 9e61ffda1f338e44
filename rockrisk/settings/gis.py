"""Which GDAL and GEOS libraries GeoDjango loads (docs/adr/0005-one-gdal-per-process.md).

Workers import both rasterio (the simulator's raster I/O) and GeoDjango. rasterio's wheel ships
its own GDAL (3.10), GEOS and PROJ; letting GeoDjango load Debian's GDAL 3.6 beside it would put
two GDAL versions in one process. So by default GeoDjango uses the libraries that rasterio ships:
one GDAL per process, and a GDAL new enough (>= 3.9) for Django to block file and network
access when it parses spatial references. ``ROCKRISK_GDAL=system`` uses Debian's libraries
instead (they are installed by scripts/setup.sh either way, for gdal-bin and PostGIS).
"""

import glob
import os


def bundled_library(prefix: str) -> str | None:
    """Return the path of ``prefix*.so*`` in rasterio's bundled libraries, if present."""
    try:
        import rasterio
    except ImportError:
        return None
    libs = os.path.join(os.path.dirname(os.path.dirname(rasterio.__file__)), "rasterio.libs")
    matches = sorted(glob.glob(os.path.join(libs, f"{prefix}-*.so*")))
    return matches[0] if matches else None


def gis_libraries() -> dict[str, str]:
    """Settings entries GDAL_LIBRARY_PATH / GEOS_LIBRARY_PATH (empty: Django's search)."""
    if os.environ.get("ROCKRISK_GDAL", "bundled") == "system":
        return {}
    found = {}
    gdal = bundled_library("libgdal")
    geos = bundled_library("libgeos_c")
    if gdal and geos:
        found = {"GDAL_LIBRARY_PATH": gdal, "GEOS_LIBRARY_PATH": geos}
    return found
