"""What the simulator is given for a scenario: terrain, release points, parameters, lines.

Read from the site's rows and files through the simulator's public API only
(``docs/simulator-api.md``). The simulator is imported inside the functions: a web process
that never simulates does not load it. Used by the pipeline (``risk.pipeline.chunks``) and by
the calibration (``risk.calibration.services``).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
from django.contrib.gis.geos import Point

from risk.analyses.models import Scenario
from risk.sites.models import Site

__all__ = [
    "MIN_FRAGMENT_FRACTION_KEY",
    "SOURCE_ORDER_SEED",
    "scenario_inputs",
    "simulation_params",
    "site_terrain",
    "source_points",
]

#: Seed of the fixed permutation of release points (see ``source_points``).
SOURCE_ORDER_SEED = 20201


@lru_cache(maxsize=8)
def _terrain(dem_path: str, landcover_path: str | None, mtime: float):
    from simulator import Terrain

    return Terrain.from_geotiff(dem_path, landcover=landcover_path)


def site_terrain(site: Site):
    """The site's Terrain, cached per worker process by file path and modification time."""
    dem_path = site.dem.path
    landcover = site.landcover.path if site.landcover else None
    return _terrain(dem_path, landcover, Path(dem_path).stat().st_mtime)


def source_points(site: Site, terrain) -> np.ndarray:
    """Release points (n, 2) in m: source points as they are, source areas sampled at the
    centres of the DEM cells they contain, in a fixed pseudo-random order."""
    points: list[tuple[float, float]] = []
    cell = terrain.cell_size
    xmin0, ymin0, _, _ = terrain.bounds
    for source in site.source_areas.order_by("id"):
        geom = source.geom
        if geom.geom_type == "Point":
            points.append((geom.x, geom.y))
            continue
        prepared = geom.prepared
        xmin, ymin, xmax, ymax = geom.extent
        # cell centres on the DEM grid inside the polygon's bounding box
        i0 = int(np.floor((xmin - xmin0) / cell))
        i1 = int(np.ceil((xmax - xmin0) / cell))
        j0 = int(np.floor((ymin - ymin0) / cell))
        j1 = int(np.ceil((ymax - ymin0) / cell))
        for j in range(j0, j1 + 1):
            y = ymin0 + (j + 0.5) * cell
            for i in range(i0, i1 + 1):
                x = xmin0 + (i + 0.5) * cell
                if prepared.contains(Point(x, y, srid=site.srid)):
                    points.append((x, y))
    if not points:
        raise ValueError(f"site {site.name!r} has no release points: add a source area")
    array = np.array(sorted(set(points), key=lambda p: (p[1], p[0])), dtype=np.float64)
    # Release k starts from point k % n: a fixed permutation spreads any run of consecutive
    # releases (a chunk, or a scenario of fewer releases than points) over all source cells.
    return array[np.random.default_rng(SOURCE_ORDER_SEED).permutation(len(array))]


#: Risk-level keys of a site's parameters that are not SimulationParams fields.
MIN_FRAGMENT_FRACTION_KEY = "min_fragment_fraction"


def simulation_params(parameters: dict, volumes: list[float]):
    """SimulationParams and Releases keyword arguments from a scenario's parameter JSON.

    The JSON holds SimulationParams' scalar fields at the top level, ``default_material`` and
    ``materials`` ({land-cover class: Material fields}) as objects, ``releases`` (Releases
    keyword arguments except points and volumes), and ``min_fragment_fraction``: fragments
    smaller than this fraction of the class's largest released block (m3/m3) are not
    tracked, so the fragment count per release stays bounded for large volume classes; the
    simulator's ``min_fragment_volume`` (m3) is the larger of the two.
    """
    from simulator import Material, SimulationParams

    parameters = dict(parameters or {})
    release_kwargs = dict(parameters.pop("releases", {}) or {})
    fraction = parameters.pop(MIN_FRAGMENT_FRACTION_KEY, None)
    default_material = parameters.pop("default_material", None)
    materials = parameters.pop("materials", None)
    kwargs = dict(parameters)
    if default_material is not None:
        kwargs["default_material"] = Material(**default_material)
    if materials:
        kwargs["materials"] = {int(k): Material(**v) for k, v in materials.items()}
    if fraction is not None:
        floor = float(fraction) * max(volumes)
        kwargs["min_fragment_volume"] = max(
            float(kwargs.get("min_fragment_volume", SimulationParams().min_fragment_volume)), floor
        )
    return SimulationParams(**kwargs), release_kwargs


def scenario_inputs(scenario: Scenario):
    """Everything ``simulate`` needs for a scenario, except the release range."""
    from simulator import ControlLine, Fence, Releases

    site = scenario.site
    terrain = site_terrain(site)
    volumes = [float(v) for v in scenario.volume_class.representative_volumes]
    params, release_kwargs = simulation_params(scenario.parameters, volumes)
    releases = Releases(points=source_points(site, terrain), volumes=volumes, **release_kwargs)
    sections = list(site.trail_sections.order_by("id"))
    lines = [ControlLine(coords=np.array(s.geom.coords, dtype=np.float64)) for s in sections]
    fences = []
    if scenario.fences:
        fences = [
            Fence(
                coords=np.array(f.geom.coords, dtype=np.float64),
                height=f.height_m,
                capacity_kj=f.capacity_kj,
            )
            for f in site.fences.order_by("id")
        ]
    return terrain, releases, params, fences, lines, sections
