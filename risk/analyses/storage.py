"""The files of a scenario under ``MEDIA_ROOT/scenarios/<scenario id>/``.

A chunk's rasters (``chunk-NNNNN.npz``, written by every run of the chunk, atomically), the
scenario's merged rasters as GeoTIFFs on the DEM grid (``<kind>.tif``, through
``simulator.io.write_geotiff``) and its sample of trajectories (``trajectories.json``, site
CRS, m). Files are written under a temporary name of their own and renamed into place: two runs
of one chunk (at-least-once delivery, ADR 0001) may write at the same time, with identical
content.
"""

from __future__ import annotations

import json
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from django.conf import settings

from risk.analyses.models import Chunk, Scenario

__all__ = [
    "TRAJECTORY_MAX_LINES",
    "TRAJECTORY_MAX_VERTICES",
    "TRAJECTORY_SAMPLE_RELEASES",
    "chunk_raster_path",
    "chunk_rasters_merged",
    "chunk_rasters_save",
    "dem_grid",
    "scenario_folder",
    "scenario_raster_write",
    "trajectories_path",
    "trajectories_write",
]

#: Trajectories (every fragment) of the first releases of chunk 0 of each scenario are kept
#: for display, as a JSON file next to the rasters.
TRAJECTORY_SAMPLE_RELEASES = 8
#: At most this many polylines are kept per scenario (every release's first fragments before
#: any release's later ones), each thinned to at most TRAJECTORY_MAX_VERTICES vertices, so the
#: map's trajectory layer stays light.
TRAJECTORY_MAX_LINES = 60
TRAJECTORY_MAX_VERTICES = 120


def scenario_folder(scenario_id: int) -> Path:
    """The folder of a scenario's files."""
    return Path(settings.MEDIA_ROOT) / "scenarios" / str(scenario_id)


def chunk_raster_path(chunk: Chunk) -> Path:
    """Where a chunk's rasters are kept until its scenario is finalised (npz)."""
    return scenario_folder(chunk.scenario_id) / f"chunk-{chunk.index:05d}.npz"


def chunk_rasters_save(chunk: Chunk, rasters: Mapping[str, np.ndarray]) -> None:
    """Store a chunk's rasters (``SimulationResult.rasters``) atomically."""
    raster_path = chunk_raster_path(chunk)
    raster_path.parent.mkdir(parents=True, exist_ok=True)
    # a temporary name of this run alone: two runs of one chunk may write at the same time
    tmp = raster_path.with_name(f"{raster_path.stem}.{uuid.uuid4().hex}.tmp.npz")
    np.savez_compressed(tmp, **rasters)
    tmp.replace(raster_path)  # atomic; a duplicate run writes identical content


def chunk_rasters_merged(chunks: Iterable[Chunk]) -> dict[str, np.ndarray]:
    """The chunks' rasters merged: ``max_*`` arrays by maximum, the others summed."""
    merged: dict[str, np.ndarray] = {}
    for chunk in chunks:
        with np.load(chunk_raster_path(chunk)) as data:
            for name in data.files:
                array = data[name]
                if name not in merged:
                    merged[name] = array.copy()
                elif name.startswith("max_"):
                    np.maximum(merged[name], array, out=merged[name])
                else:
                    merged[name] += array
    return merged


def dem_grid(site) -> tuple:
    """(CRS, affine transform) of the site's DEM, the grid of every raster of its scenarios."""
    import rasterio

    with rasterio.open(site.dem.path) as dem:
        return dem.crs, dem.transform


def scenario_raster_write(scenario_id: int, kind: str, array: np.ndarray, grid: tuple) -> str:
    """Write one raster of a scenario as a float32 GeoTIFF (deflate) on ``grid`` (see
    :func:`dem_grid`); returns its storage name (relative to ``MEDIA_ROOT``)."""
    from simulator.io import write_geotiff

    crs, transform = grid
    folder = scenario_folder(scenario_id)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{kind}.tif"
    write_geotiff(path, array, transform, crs, nodata=None, dtype="float32")
    return str(path.relative_to(settings.MEDIA_ROOT))


def trajectories_path(scenario_id: int) -> Path:
    """Where a scenario's sample of trajectories is stored (JSON, site CRS, m)."""
    return scenario_folder(scenario_id) / "trajectories.json"


def trajectories_write(result, scenario: Scenario) -> None:
    """Keep a thinned sample of ``result``'s trajectories for the map (see the constants)."""
    lines = []
    ids = np.asarray(result.trajectory_ids).reshape(-1, 2)
    # every release's first fragments before any release's later ones
    order = np.lexsort((ids[:, 0], ids[:, 1])) if len(ids) else []
    for index in order:
        if len(lines) >= TRAJECTORY_MAX_LINES:
            break
        polyline = result.trajectories[index]
        release, fragment = ids[index]
        step = max(1, int(np.ceil(len(polyline) / TRAJECTORY_MAX_VERTICES)))
        thinned = polyline[::step]
        if len(thinned) and not np.array_equal(thinned[-1], polyline[-1]):
            thinned = np.vstack([thinned, polyline[-1]])
        if len(thinned) < 2:
            continue
        lines.append(
            {
                "release": int(release),
                "fragment": int(fragment),
                "coords": np.round(thinned[:, :3], 3).tolist(),
            }
        )
    path = trajectories_path(scenario.pk)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"trajectories.{uuid.uuid4().hex}.tmp")
    tmp.write_text(json.dumps({"srid": scenario.site.srid, "lines": lines}))
    tmp.replace(path)
