"""The analysis pipeline: scenarios split into chunks of releases, run on Celery workers.

Delivery is at least once (docs/adr/0001-at-least-once-chunks.md): a chunk may run twice (a
duplicate delivery, or a re-delivery after its worker died). Its result is written in one
transaction keyed by the chunk, after re-reading the chunk row ``FOR UPDATE``: the first run
to commit wins, a later one finds the chunk done and writes nothing. Seeds are keyed by
(scenario seed, global release index) inside the simulator, so a chunk's numbers do not depend
on which worker ran it, on how the scenario was split, or on how many workers there are.

Functions here are the services of the pipeline; ``risk.tasks`` only calls them with ids.
"""

from __future__ import annotations

import logging
import socket
import time
import uuid
from functools import lru_cache
from pathlib import Path

import numpy as np
from django.conf import settings
from django.db import transaction
from django.db.models import F
from django.utils import timezone

from . import reach
from .models import (
    Analysis,
    Chunk,
    Deposit,
    Scenario,
    ScenarioRaster,
    SectionChunkResult,
    SectionReach,
    Status,
)

logger = logging.getLogger(__name__)

#: Deposits are stored as points for the releases with a global index below this (per
#: scenario): enough for the map and the RBSD/runout charts without storing every fragment
#: of every release. The rasters hold the deposits of all releases.
DEPOSIT_SAMPLE_RELEASES = 25

#: Seed of the fixed permutation of release points (see ``source_points``).
SOURCE_ORDER_SEED = 20201

#: Trajectories (every fragment) of the first releases of chunk 0 of each scenario are kept
#: for display, as a JSON file next to the rasters.
TRAJECTORY_SAMPLE_RELEASES = 8
#: At most this many polylines are kept per scenario (every release's first fragments before
#: any release's later ones), each thinned to at most TRAJECTORY_MAX_VERTICES vertices, so the
#: map's trajectory layer stays light.
TRAJECTORY_MAX_LINES = 60
TRAJECTORY_MAX_VERTICES = 120

RASTER_KINDS = {
    # kind: (array in SimulationResult.rasters, unit shown, scale from SI)
    "passages": ("passages", "fragment passages", 1.0),
    "reach_probability": ("reach_count", "share of releases", None),
    "max_energy_kj": ("max_energy", "kJ", 1e-3),
    "max_height_m": ("max_height", "m", 1.0),
    "deposit_count": ("deposit_count", "fragments", 1.0),
    "deposit_volume": ("deposit_volume", "m3", 1.0),
}


# --- enqueueing -------------------------------------------------------------------------------
def analysis_enqueue(analysis_id: int) -> int:
    """Send every chunk of the analysis that is not done to the workers, after commit.

    Safe to call again (for example to resume after all workers died): chunks already done
    are not sent, and a chunk sent twice counts once. Returns the number of chunks sent.
    """
    from .tasks import run_chunk

    pending = list(
        Chunk.objects.filter(scenario__analysis_id=analysis_id)
        .exclude(status=Status.DONE)
        .order_by("scenario__volume_class__lower_m3", "scenario_id", "index")
        .values_list("id", flat=True)
    )
    Analysis.objects.filter(pk=analysis_id, status=Status.QUEUED).update(
        status=Status.RUNNING, started=timezone.now()
    )

    def _send() -> None:
        for chunk_id in pending:
            run_chunk.delay(chunk_id)

    transaction.on_commit(_send)
    return len(pending)


# --- inputs for the simulator -------------------------------------------------------------------
@lru_cache(maxsize=8)
def _terrain(dem_path: str, landcover_path: str | None, mtime: float):
    from simulator import Terrain

    return Terrain.from_geotiff(dem_path, landcover=landcover_path)


def site_terrain(site):
    """The site's Terrain, cached per worker process by file path and modification time."""
    dem_path = site.dem.path
    landcover = site.landcover.path if site.landcover else None
    return _terrain(dem_path, landcover, Path(dem_path).stat().st_mtime)


def source_points(site, terrain) -> np.ndarray:
    """Release points (n, 2) in m: source points as they are, source areas sampled at the
    centres of the DEM cells they contain, in a fixed pseudo-random order."""
    from django.contrib.gis.geos import Point
    from django.contrib.gis.geos.prepared import PreparedGeometry  # noqa: F401 - doc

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


# --- running a chunk ------------------------------------------------------------------------------
def _json_keys(mapping: dict) -> dict[str, float]:
    """``{f: value}`` with string keys, as a JSON column stores it."""
    return {str(int(k)): v for k, v in sorted(mapping.items())}


def _chunk_raster_path(chunk: Chunk) -> Path:
    folder = Path(settings.MEDIA_ROOT) / "scenarios" / str(chunk.scenario_id)
    return folder / f"chunk-{chunk.index:05d}.npz"


def chunk_run(*, chunk_id: int) -> str:
    """Simulate one chunk and store its result exactly once. Returns what happened."""
    from simulator import simulate

    chunk = Chunk.objects.select_related("scenario__site", "scenario__volume_class").get(
        pk=chunk_id
    )
    if chunk.status == Status.DONE:
        return "already done"
    scenario = chunk.scenario
    Chunk.objects.filter(pk=chunk.pk).exclude(status=Status.DONE).update(
        status=Status.RUNNING, attempts=F("attempts") + 1, worker=socket.gethostname()
    )
    Scenario.objects.filter(pk=scenario.pk, status=Status.QUEUED).update(
        status=Status.RUNNING, started=timezone.now()
    )
    started = time.perf_counter()
    try:
        terrain, releases, params, fences, lines, sections = scenario_inputs(scenario)
        result = simulate(
            terrain,
            releases,
            params,
            fences=fences,
            control_lines=lines,
            fragmentation=scenario.fragmentation,
            seed=scenario.seed,
            release_start=chunk.release_start,
            n_releases=chunk.n_releases,
            keep_trajectories=TRAJECTORY_SAMPLE_RELEASES if chunk.index == 0 else 0,
        )
    except Exception as exc:
        _chunk_failed(chunk, scenario, exc)
        raise
    elapsed = time.perf_counter() - started

    raster_path = _chunk_raster_path(chunk)
    raster_path.parent.mkdir(parents=True, exist_ok=True)
    # a temporary name of this run alone: two runs of one chunk may write at the same time
    tmp = raster_path.with_name(f"{raster_path.stem}.{uuid.uuid4().hex}.tmp.npz")
    np.savez_compressed(tmp, **result.rasters)
    tmp.replace(raster_path)  # atomic; a duplicate run writes identical content
    if chunk.index == 0:
        _write_trajectories(result, scenario)

    with transaction.atomic():
        locked = Chunk.objects.select_for_update().get(pk=chunk.pk)
        if locked.status == Status.DONE:
            return "duplicate discarded"
        rows = []
        for line_index, section in enumerate(sections):
            counts, width_sums = reach.section_reach_counts(
                result.crossings, line_index, chunk.release_start, chunk.n_releases
            )
            rows.append(
                SectionChunkResult(
                    chunk=locked,
                    section=section,
                    n_releases=chunk.n_releases,
                    counts=_json_keys(counts),
                    width_sum=_json_keys(width_sums),
                )
            )
        SectionChunkResult.objects.bulk_create(rows)
        Deposit.objects.bulk_create(_deposit_rows(result, scenario, locked), batch_size=2000)
        locked.status = Status.DONE
        locked.elapsed_s = elapsed
        locked.error = ""
        locked.save(update_fields=["status", "elapsed_s", "error"])
        Scenario.objects.filter(pk=scenario.pk).update(chunks_done=F("chunks_done") + 1)
    scenario_finalize_if_complete(scenario_id=scenario.pk)
    return "stored"


def trajectories_path(scenario_id: int) -> Path:
    """Where a scenario's sample of trajectories is stored (JSON, site CRS, m)."""
    return Path(settings.MEDIA_ROOT) / "scenarios" / str(scenario_id) / "trajectories.json"


def _write_trajectories(result, scenario) -> None:
    import json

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


def _deposit_rows(result, scenario, chunk) -> list[Deposit]:
    from django.contrib.gis.geos import Point

    deposits = result.deposits
    keep = deposits[deposits["release"] < DEPOSIT_SAMPLE_RELEASES]
    srid = scenario.site.srid
    return [
        Deposit(
            scenario=scenario,
            chunk=chunk,
            geom=Point(float(d["x"]), float(d["y"]), srid=srid),
            volume_m3=float(d["volume"]),
            release=int(d["release"]),
            generation=int(d["generation"]),
            status=int(d["status"]),
            runout_m=float(d["runout"]),
        )
        for d in keep
    ]


def _chunk_failed(chunk: Chunk, scenario: Scenario, exc: Exception) -> None:
    message = f"{type(exc).__name__}: {exc}"[:2000]
    Chunk.objects.filter(pk=chunk.pk).exclude(status=Status.DONE).update(
        status=Status.FAILED, error=message
    )
    Scenario.objects.filter(pk=scenario.pk).update(status=Status.FAILED, error=message)
    Analysis.objects.filter(pk=scenario.analysis_id).update(
        status=Status.FAILED, error=message, finished=timezone.now()
    )


# --- finalising ----------------------------------------------------------------------------------
def scenario_finalize_if_complete(*, scenario_id: int) -> bool:
    """When every chunk is done, aggregate the chunks into SectionReach rows and rasters.

    Runs under a row lock on the scenario, so two workers finishing the last two chunks at the
    same time finalise once. Returns True when this call finalised it.
    """
    with transaction.atomic():
        scenario = Scenario.objects.select_for_update().select_related("site").get(pk=scenario_id)
        if scenario.status == Status.DONE:
            return False
        chunks = list(scenario.chunks.order_by("index"))
        if any(c.status != Status.DONE for c in chunks):
            return False
        _aggregate_reach(scenario, chunks)
        _aggregate_rasters(scenario, chunks)
        scenario.status = Status.DONE
        scenario.finished = timezone.now()
        scenario.chunks_done = len(chunks)
        scenario.elapsed_s = sum(c.elapsed_s or 0.0 for c in chunks)
        scenario.save(update_fields=["status", "finished", "chunks_done", "elapsed_s"])
    analysis_finalize_if_complete(analysis_id=scenario.analysis_id)
    return True


def _aggregate_reach(scenario: Scenario, chunks: list[Chunk]) -> None:
    SectionReach.objects.filter(scenario=scenario).delete()
    by_section: dict[int, list[SectionChunkResult]] = {}
    for row in SectionChunkResult.objects.filter(chunk__in=chunks).order_by("chunk__index"):
        by_section.setdefault(row.section_id, []).append(row)
    reaches = []
    for section_id, rows in sorted(by_section.items()):
        counts, width_sums = reach.combine_counts((r.counts, r.width_sum) for r in rows)
        distribution, mean_width = reach.reach_distribution(counts, width_sums)
        # per chunk, in chunk order, for the confidence intervals
        chunk_reach = [
            {"n": r.n_releases, "counts": r.counts, "width_sum": r.width_sum} for r in rows
        ]
        reaches.append(
            SectionReach(
                scenario=scenario,
                section_id=section_id,
                n_releases=sum(counts.values()),
                distribution=_json_keys(distribution),
                mean_width=_json_keys(mean_width),
                reach_probability=min(1.0, reach.reach_probability(distribution)),
                chunk_reach=chunk_reach,
            )
        )
    SectionReach.objects.bulk_create(reaches)


def _aggregate_rasters(scenario: Scenario, chunks: list[Chunk]) -> None:
    """Merge the chunks' rasters (sums, maxima) and store them as GeoTIFFs on the DEM grid."""
    import rasterio

    merged: dict[str, np.ndarray] = {}
    for chunk in chunks:
        with np.load(_chunk_raster_path(chunk)) as data:
            for name in data.files:
                array = data[name]
                if name not in merged:
                    merged[name] = array.copy()
                elif name.startswith("max_"):
                    np.maximum(merged[name], array, out=merged[name])
                else:
                    merged[name] += array
    n_releases = sum(c.n_releases for c in chunks)
    site = scenario.site
    with rasterio.open(site.dem.path) as dem:
        profile = {
            "driver": "GTiff",
            "height": dem.height,
            "width": dem.width,
            "count": 1,
            "crs": dem.crs,
            "transform": dem.transform,
            "compress": "deflate",
        }
    out_dir = Path(settings.MEDIA_ROOT) / "scenarios" / str(scenario.pk)
    out_dir.mkdir(parents=True, exist_ok=True)
    ScenarioRaster.objects.filter(scenario=scenario).delete()
    for kind, (source, _unit, scale) in RASTER_KINDS.items():
        if source not in merged:
            continue
        array = merged[source].astype(np.float64)
        array = array / max(n_releases, 1) if scale is None else array * scale
        path = out_dir / f"{kind}.tif"
        with rasterio.open(path, "w", dtype="float32", nodata=None, **profile) as dst:
            dst.write(array.astype(np.float32), 1)
        ScenarioRaster.objects.create(
            scenario=scenario,
            kind=kind,
            file=str(path.relative_to(settings.MEDIA_ROOT)),
            min_value=float(array.min()),
            max_value=float(array.max()),
        )


def analysis_finalize_if_complete(*, analysis_id: int) -> bool:
    """Mark the analysis done when all its scenarios are."""
    with transaction.atomic():
        analysis = Analysis.objects.select_for_update().get(pk=analysis_id)
        if analysis.status in (Status.DONE, Status.FAILED):
            return False
        if analysis.scenarios.exclude(status=Status.DONE).exists():
            return False
        analysis.status = Status.DONE
        analysis.finished = timezone.now()
        analysis.save(update_fields=["status", "finished"])
        # in the same transaction: whoever sees the analysis done sees its risk history too
        # (a magnitude-frequency change right after cannot slip in before the snapshots)
        _risk_snapshots_after(analysis)
    return True


def _risk_snapshots_after(analysis: Analysis) -> None:
    """Store the new QRA with its versions (the risk history), in a savepoint of the caller's
    transaction. A failure here is logged and rolled back to the savepoint: the analysis is
    done either way, and the next re-run writes the snapshots."""
    from .reruns import risk_snapshots_write

    try:
        with transaction.atomic():
            risk_snapshots_write(site=analysis.site, reason=f"analysis {analysis.pk} finished")
    except Exception:
        logger.exception("risk snapshots of analysis %s not written", analysis.pk)


def analysis_progress(analysis: Analysis) -> dict:
    """Chunks done / total over the whole scenario matrix."""
    chunks = Chunk.objects.filter(scenario__analysis=analysis)
    total = chunks.count()
    done = chunks.filter(status=Status.DONE).count()
    return {
        "chunks_done": done,
        "chunks_total": total,
        "fraction": (done / total) if total else 0.0,
        "status": analysis.status,
    }
