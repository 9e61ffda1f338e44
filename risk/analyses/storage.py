"""Where a scenario's bulk outputs are kept, so that every worker and web server reach them.

- A chunk's rasters are packed (sparse, compressed: :func:`rasters_pack`) into its
  ``ChunkOutput`` row with its per-cell energy and height histograms (:func:`histograms_pack`,
  reached cells only), written in the transaction that marks the chunk done (so a duplicate
  run writes nothing, ADR 0001) and deleted when its scenario is finalised.
- A scenario's merged rasters are GeoTIFFs on the DEM grid, saved through Django's default
  storage (:func:`scenario_raster_write`): files under MEDIA_ROOT or rows of the database
  storage (``ROCKRISK_STORAGE``, docs/deployment.md).
- Its sample of trajectories is JSON on the scenario row (:func:`trajectories_sample`).

Nothing here reads or writes a path of another process's disk: a worker on another host with
another MEDIA_ROOT works (``tests/pipeline/test_multihost.py``).
"""

from __future__ import annotations

import io
import tempfile
from collections.abc import Iterable, Mapping

import numpy as np
from django.core.files import File
from django.core.files.storage import default_storage

from risk.analyses.models import Chunk, ChunkOutput, Scenario
from risk.core.scratch import scratch_folder
from risk.core.stored import local_copy

__all__ = [
    "RASTER_TAGS",
    "TRAJECTORY_MAX_LINES",
    "TRAJECTORY_MAX_VERTICES",
    "TRAJECTORY_SAMPLE_RELEASES",
    "chunk_histograms_merged",
    "chunk_rasters_merged",
    "dem_grid",
    "histograms_pack",
    "histograms_unpack",
    "rasters_pack",
    "rasters_unpack",
    "scenario_raster_name",
    "scenario_raster_write",
    "trajectories_sample",
]

#: Trajectories (every fragment) of the first releases of a scenario are kept for display.
TRAJECTORY_SAMPLE_RELEASES = 8
#: At most this many polylines are kept per scenario (every release's first fragments before
#: any release's later ones), each thinned to at most TRAJECTORY_MAX_VERTICES vertices, so the
#: map's trajectory layer stays light.
TRAJECTORY_MAX_LINES = 60
#: ... recorded by the kernel only for the fragments whose id is below this (the sample takes
#: the lowest ids first): a fragmental 300 m3 block flies about 430,000 particles a release on
#: avaGar, and recording all of them took 1.8 GB for two releases of 150 m3 (a worker of the
#: first chunk reached 9.4 GiB) for 60 lines.
TRAJECTORY_KEEP_FRAGMENTS = 4096
TRAJECTORY_MAX_VERTICES = 120

#: GeoTIFF metadata of a scenario raster kind: its unit and what it is.
RASTER_TAGS = {
    "passages": ("fragments", "real fragments entering the cell (weighted), all releases"),
    "reach_probability": ("1", "share of the releases with a harmful fragment in the cell"),
    "max_energy_kj": ("kJ", "largest kinetic energy seen of a harmful fragment in the cell"),
    "max_height_m": ("m", "largest passing height seen of a harmful fragment above the ground"),
    "deposit_count": ("fragments", "real fragments that stopped in the cell (weighted)"),
    "deposit_volume": ("m3", "volume that stopped in the cell"),
    **{
        f"{quantity}_p{q}": (
            unit,
            f"{q}th percentile of the {what} of the harmful fragments entering the cell "
            "(weighted by the real fragments; NaN where none entered)",
        )
        for quantity, unit, what in (
            ("energy", "kJ", "kinetic energy"),
            ("height", "m", "passing height above the ground"),
        )
        for q in (50, 95, 99)
    },
}


def rasters_pack(rasters: Mapping[str, np.ndarray]) -> bytes:
    """Pack rasters (same shape) into bytes: per raster the flat indices of its non-zero
    cells and their values, compressed. Exact: :func:`rasters_unpack` restores every bit."""
    arrays: dict[str, np.ndarray] = {}
    for name, array in rasters.items():
        array = np.asarray(array)
        flat = array.ravel()
        index = np.flatnonzero(flat)
        arrays[f"{name}.shape"] = np.asarray(array.shape, dtype=np.int64)
        arrays[f"{name}.index"] = index.astype(np.int64)
        arrays[f"{name}.value"] = flat[index]
        arrays[f"{name}.dtype"] = np.frombuffer(array.dtype.str.encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def rasters_unpack(data: bytes) -> dict[str, np.ndarray]:
    """The dense rasters packed by :func:`rasters_pack`."""
    out: dict[str, np.ndarray] = {}
    with np.load(io.BytesIO(bytes(data)), allow_pickle=False) as packed:
        names = sorted({key.rsplit(".", 1)[0] for key in packed.files})
        for name in names:
            dtype = np.dtype(packed[f"{name}.dtype"].tobytes().decode())
            shape = tuple(int(v) for v in packed[f"{name}.shape"])
            dense = np.zeros(int(np.prod(shape)), dtype=dtype)
            dense[packed[f"{name}.index"]] = packed[f"{name}.value"]
            out[name] = dense.reshape(shape)
    return out


def histograms_pack(histograms: Mapping) -> bytes:
    """Pack a result's ``{quantity: SparseHistogram}`` (``simulator.percentiles``) into bytes:
    per quantity its grid shape, its bin layout, its reached cells and the non-zero bins of
    their counts, compressed. Exact: :func:`histograms_unpack` restores every bit."""
    arrays: dict[str, np.ndarray] = {}
    for name, histogram in histograms.items():
        layout = histogram.layout
        counts = np.asarray(histogram.counts).ravel()
        nonzero = np.flatnonzero(counts)
        arrays[f"{name}.shape"] = np.asarray(histogram.shape, dtype=np.int64)
        arrays[f"{name}.layout"] = np.array(
            [layout.lower, layout.per_decade, layout.decades], dtype=np.float64
        )
        arrays[f"{name}.cell"] = np.asarray(histogram.cell, dtype=np.int64)
        arrays[f"{name}.index"] = nonzero.astype(np.int64)
        arrays[f"{name}.value"] = counts[nonzero]
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def histograms_unpack(data: bytes) -> dict:
    """The ``{quantity: SparseHistogram}`` packed by :func:`histograms_pack` ({} for none).
    Runs where the simulator is loaded (a worker): it builds ``simulator.percentiles``
    objects."""
    from simulator.percentiles import HISTOGRAM_LAYOUTS, SparseHistogram

    data = bytes(data or b"")
    if not data:
        return {}
    out = {}
    with np.load(io.BytesIO(data), allow_pickle=False) as packed:
        for name in sorted({key.rsplit(".", 1)[0] for key in packed.files}):
            layout = HISTOGRAM_LAYOUTS[name]
            lower, per_decade, decades = packed[f"{name}.layout"].tolist()
            if (lower, per_decade, decades) != (layout.lower, layout.per_decade, layout.decades):
                raise RuntimeError(f"stored {name} histograms have other bins than {layout}")
            cell = packed[f"{name}.cell"]
            counts = np.zeros(len(cell) * layout.n_bins)
            counts[packed[f"{name}.index"]] = packed[f"{name}.value"]
            out[name] = SparseHistogram(
                layout=layout,
                shape=tuple(int(v) for v in packed[f"{name}.shape"]),
                cell=cell,
                counts=counts.reshape(len(cell), layout.n_bins),
            )
    return out


def chunk_histograms_merged(chunks: Iterable[Chunk]) -> dict:
    """The chunks' energy and height histograms (their ChunkOutput rows) added bin by bin:
    exact, so the same however the releases were split (dyadic weights, ADR 0010). {} when
    a chunk stored none (a chunk written before the histograms were kept)."""
    from simulator.percentiles import merge_histogram_maps

    ids = [c.pk for c in chunks]
    stored = dict(
        ChunkOutput.objects.filter(chunk_id__in=ids).values_list("chunk_id", "histograms")
    )
    return merge_histogram_maps(histograms_unpack(stored.get(i, b"")) for i in ids)


def chunk_rasters_merged(chunks: Iterable[Chunk]) -> dict[str, np.ndarray]:
    """The chunks' rasters merged (their ChunkOutput rows): ``max_*`` arrays by maximum, the
    others summed, in chunk order (exact: the weights are dyadic, ADR 0010)."""
    merged: dict[str, np.ndarray] = {}
    ids = [c.pk for c in chunks]
    outputs = dict(ChunkOutput.objects.filter(chunk_id__in=ids).values_list("chunk_id", "rasters"))
    missing = [i for i in ids if i not in outputs]
    if missing:
        raise RuntimeError(f"chunks {missing[:5]} have no stored outputs")
    for chunk_id in ids:
        for name, array in rasters_unpack(outputs[chunk_id]).items():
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

    with rasterio.open(local_copy(site.dem)) as dem:
        return dem.crs, dem.transform


def scenario_raster_name(scenario_id: int, kind: str) -> str:
    """The storage name of a scenario's raster."""
    return f"scenarios/{int(scenario_id)}/{kind}.tif"


def scenario_raster_write(scenario_id: int, kind: str, array: np.ndarray, grid: tuple) -> str:
    """Write one raster of a scenario as a float32 GeoTIFF (deflate) on ``grid`` (see
    :func:`dem_grid`), with its unit in the metadata, into the default storage; returns its
    storage name (an earlier file of that name is replaced)."""
    import rasterio

    crs, transform = grid
    unit, description = RASTER_TAGS.get(kind, ("", kind))
    with tempfile.NamedTemporaryFile(dir=scratch_folder("scenario-rasters"), suffix=".tif") as tmp:
        with rasterio.open(
            tmp.name,
            "w",
            driver="GTiff",
            width=array.shape[1],
            height=array.shape[0],
            count=1,
            dtype="float32",
            crs=crs,
            transform=transform,
            # NaN marks the cells a percentile raster knows nothing of (nothing entered)
            nodata=np.nan if np.isnan(array).any() else None,
            compress="deflate",
        ) as dst:
            dst.write(np.asarray(array, dtype=np.float32), 1)
            dst.update_tags(unit=unit, quantity=kind, description=description)
            dst.set_band_unit(1, unit)
            dst.set_band_description(1, description)
        name = scenario_raster_name(scenario_id, kind)
        if default_storage.exists(name):
            default_storage.delete(name)
        with open(tmp.name, "rb") as handle:
            return default_storage.save(name, File(handle))


def trajectories_sample(result, scenario: Scenario) -> dict:
    """A thinned sample of ``result``'s trajectories for the map (see the constants):
    ``{"srid", "lines": [{"release", "fragment", "coords": [[x, y, z], ...] (m)}]}``."""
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
    return {"srid": scenario.site.srid, "lines": lines}
