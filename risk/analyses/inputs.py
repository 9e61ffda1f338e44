"""What the simulator is given for a scenario: terrain, release points, parameters, lines.

Read from the site's rows and files through the simulator's public API only
(``docs/simulator-api.md``). The simulator is imported inside the functions: a web process
that never simulates does not load it. Used by the pipeline (``risk.pipeline.chunks``) and by
the calibration (``risk.calibration.services``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from django.contrib.gis.geos import Point

from risk.analyses.models import Scenario
from risk.core.stored import local_copy, stored_checksum
from risk.sites.models import Site

__all__ = [
    "DEFAULT_HARM_VOLUME_M3",
    "MIN_FRAGMENT_FRACTION_KEY",
    "RISK_KEYS",
    "SOURCE_ORDER_SEED",
    "harm_thresholds",
    "scenario_inputs",
    "simulation_params",
    "site_materials",
    "site_terrain",
    "source_points",
]

#: Seed of the fixed permutation of release points (see ``source_points``).
SOURCE_ORDER_SEED = 20201


@lru_cache(maxsize=8)
def _terrain(dem_path: str, landcover_path: str | None, checksums: tuple):
    from simulator import Terrain

    return Terrain.from_geotiff(dem_path, landcover=landcover_path)


def site_terrain(site: Site):
    """The site's Terrain, read through the storage (any host: ``risk.core.stored``) and
    cached per process by the files' checksums."""
    dem = local_copy(site.dem)
    landcover = local_copy(site.landcover) if site.landcover else None
    checksums = (stored_checksum(site.dem), stored_checksum(site.landcover))
    return _terrain(str(dem), str(landcover) if landcover else None, checksums)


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
#: Every risk-level key a scenario's parameters may hold besides the simulator's: the harm
#: thresholds (ADR 0010), the stop rule (ADR 0011), the chunk length (s).
RISK_KEYS = (
    MIN_FRAGMENT_FRACTION_KEY,
    "harm_volume_m3",
    "harm_energy_kj",
    "stop_rule",
    "chunk_seconds",
)
#: m3; a fragment smaller than this cannot harm a person (a 2.7 kg stone): the default of the
#: site parameter harm_volume_m3.
DEFAULT_HARM_VOLUME_M3 = 1e-3


def harm_thresholds(parameters: dict) -> tuple[float, float]:
    """(harm volume m3, harm energy kJ) of a site's or scenario's parameters."""
    parameters = parameters or {}
    return (
        float(parameters.get("harm_volume_m3", DEFAULT_HARM_VOLUME_M3)),
        float(parameters.get("harm_energy_kj", 0.0)),
    )


def simulation_params(parameters: dict, volumes: list[float]):
    """SimulationParams and Releases keyword arguments from a scenario's parameter JSON.

    The JSON holds SimulationParams' scalar fields at the top level, ``default_material`` and
    ``materials`` ({land-cover class: entry}, resolved by :func:`site_materials`: a library
    preset name, {material, overrides} or Material fields), ``releases`` (Releases
    keyword arguments except points and volumes), and ``min_fragment_fraction``: fragments
    smaller than this fraction of the class's largest released block (m3/m3) are not
    tracked, so the fragment count per release stays bounded for large volume classes; the
    simulator's ``min_fragment_volume`` (m3) is the larger of the two.

    The harm volume (``harm_volume_m3``, default 1e-3 m3) is also the simulator's
    ``track_volume`` (every harmful fragment flies one by one, ADR 0010) and ``raster_volume``
    (the reach, energy and height rasters show harmful fragments) unless those are given.
    The other risk-level keys (``RISK_KEYS``) are not the simulator's.
    """
    from simulator import SimulationParams

    parameters = dict(parameters or {})
    release_kwargs = dict(parameters.pop("releases", {}) or {})
    harm_volume, _harm_energy = harm_thresholds(parameters)
    parameters.setdefault("track_volume", harm_volume)
    parameters.setdefault("raster_volume", harm_volume)
    fraction = parameters.pop(MIN_FRAGMENT_FRACTION_KEY, None)
    for key in RISK_KEYS:
        parameters.pop(key, None)
    mapping = site_materials(parameters)
    parameters.pop("default_material", None)
    parameters.pop("materials", None)
    kwargs = dict(parameters)
    kwargs["default_material"] = mapping.default
    if mapping.classes:
        kwargs["materials"] = dict(mapping.classes)
    if fraction is not None:
        floor = float(fraction) * max(volumes)
        kwargs["min_fragment_volume"] = max(
            float(kwargs.get("min_fragment_volume", SimulationParams().min_fragment_volume)), floor
        )
    return SimulationParams(**kwargs), release_kwargs


def site_materials(parameters: dict, *, known_classes=None):
    """The materials of a site's (or scenario's) parameters: a
    ``simulator.materials.LandCoverMapping`` from ``parameters['materials']`` ({land-cover
    class: entry}) and ``parameters['default_material']`` (an entry; absent: the library's
    default, ``rockrisk-default``). An entry is a preset name (``"rockyfor3d-soil5"``),
    ``{"material": name, "overrides": {field: value}}`` or Material fields; the one resolution
    is ``simulator.materials.mapping_from_dict``. Raises ``simulator.ParameterError`` naming
    the class and the field; ``known_classes`` (the raster's codes) refuses a class not in it.
    """
    from simulator.materials import mapping_from_dict

    parameters = parameters or {}
    mapping = {"classes": parameters.get("materials") or {}}
    if parameters.get("default_material") is not None:
        mapping["default"] = parameters["default_material"]
    return mapping_from_dict(
        mapping,
        where="parameters['materials']",
        require_classes=False,
        known_classes=known_classes,
    )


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
