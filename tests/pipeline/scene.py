"""A small site for the pipeline tests: a 38-degree plane over a flat runout, in EPSG:2056.

120 m x 80 m of 2 m cells; the slope dips south from y = 1 200 080 (top) to 1 200 030, then a
flat runout. A source strip near the top, a trail section across the slope foot, a fence
above it. Two volume classes. Built through the services, as an admin would.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from django.contrib.gis.geos import LineString, Polygon

X0, Y_TOP = 2_600_000.0, 1_200_080.0
CELL = 2.0
NX, NY = 60, 40
SRID = 2056

PARAMETERS = {
    "n_releases": 48,
    "chunk_size": 8,
    "seed": 7,
    "stop_speed": 0.5,
    "min_fragment_fraction": 0.02,
    "default_material": {"break_ratio": 0.45},
    "releases": {"height": 1.0, "jitter": 1.0},
}


def write_dem(path: Path) -> Path:
    import rasterio
    from rasterio.transform import Affine

    rows = np.arange(NY)[:, None]
    y_centre = Y_TOP - (rows + 0.5) * CELL
    slope_foot = Y_TOP - 50.0
    z = 500.0 + np.where(
        y_centre > slope_foot, (y_centre - slope_foot) * np.tan(np.radians(38)), 0.0
    )
    z = z + 0.3 * (y_centre < slope_foot) * (slope_foot - y_centre) / 30.0  # a gentle counter-rise
    z = np.repeat(z, NX, axis=1).astype("float32")
    profile = dict(
        driver="GTiff",
        width=NX,
        height=NY,
        count=1,
        dtype="float32",
        crs="EPSG:2056",
        transform=Affine(CELL, 0, X0, 0, -CELL, Y_TOP),
        nodata=-9999.0,
    )
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(z, 1)
    return path


def build_site(tmp_dir: Path, name: str = "Pipeline plane"):
    from risk.sites import services

    dem = write_dem(tmp_dir / "plane.tif")
    site = services.site_create(name=name, dem_path=dem, parameters=PARAMETERS, is_synthetic=True)
    services.source_area_create(
        site=site,
        name="cliff strip",
        geom=Polygon(
            (
                (X0 + 40, Y_TOP - 8),
                (X0 + 80, Y_TOP - 8),
                (X0 + 80, Y_TOP - 4),
                (X0 + 40, Y_TOP - 4),
                (X0 + 40, Y_TOP - 8),
            ),
            srid=SRID,
        ),
    )
    services.trail_section_create(
        site=site,
        name="trail west",
        visitors_per_day=200.0,
        geom=LineString((X0 + 2, Y_TOP - 53), (X0 + 60, Y_TOP - 53), srid=SRID),
    )
    services.trail_section_create(
        site=site,
        name="trail east",
        visitors_per_day=200.0,
        geom=LineString((X0 + 60, Y_TOP - 53), (X0 + 118, Y_TOP - 53), srid=SRID),
    )
    services.fence_create(
        site=site,
        name="fence",
        height_m=4.0,
        capacity_kj=1500.0,
        geom=LineString((X0 + 20, Y_TOP - 45), (X0 + 100, Y_TOP - 45), srid=SRID),
    )
    services.volume_classes_replace(
        site=site,
        classes=[
            {
                "label": "0.1-1 m3",
                "lower_m3": 0.1,
                "upper_m3": 1.0,
                "representative_volumes": [0.5],
            },
            {
                "label": "1-10 m3",
                "lower_m3": 1.0,
                "upper_m3": 10.0,
                "representative_volumes": [3.0, 1.0],
            },
        ],
    )
    classes = list(site.volume_classes.order_by("order"))
    services.mf_table_create(
        site=site,
        frequencies={vc.pk: f for vc, f in zip(classes, (0.8, 0.1), strict=True)},
        activate=True,
    )
    for vc, v in zip(classes, (0.9, 1.0), strict=True):
        services.vulnerability_set(volume_class=vc, value=v)
    return site
