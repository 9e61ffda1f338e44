"""``simulate``: the one call that runs the trajectory kernel over a range of releases."""

from __future__ import annotations

import numpy as np

from simulator import _trajectory
from simulator.errors import ParameterError, TerrainError
from simulator.params import (
    ControlLine,
    Fence,
    Releases,
    SimulationParams,
    check_fragment_count,
)
from simulator.percentiles import ENERGY_BINS, HEIGHT_BINS, histograms_from_engine
from simulator.result import (
    CROSSING_DTYPE,
    DEPOSIT_DTYPE,
    FENCE_EVENT_DTYPE,
    SimulationResult,
    _cast,
    _world_weights,
    deposit_rasters,
)
from simulator.splitting import CloneWorlds, Splitting
from simulator.terrain import Terrain

__all__ = ["simulate"]

_TILE = 8           # bilinear patches per side of an adaptive-step slope tile
_CHUNK = 512        # releases per kernel call between progress callbacks (no effect on results)


def _lines_dict(polylines, heights=None, capacities=None) -> dict:
    """Flatten polylines (each an (n, 2) array, m) into the kernel's segment arrays."""
    if not polylines:
        return dict(nlines=0, nseg=0)
    seg, seg_line, ch0, slen, last, s0, lbox = [], [], [], [], [], [0], []
    for li, c in enumerate(polylines):
        a, b = c[:-1], c[1:]
        lengths = np.hypot(*(b - a).T)
        seg.append(np.hstack([a, b]))
        seg_line.append(np.full(len(a), li, dtype=np.int64))
        ch0.append(np.concatenate([[0.0], np.cumsum(lengths)[:-1]]))
        slen.append(lengths)
        lst = np.zeros(len(a), dtype=np.int64)
        lst[-1] = 1
        last.append(lst)
        s0.append(s0[-1] + len(a))
        lbox.append([c[:, 0].min(), c[:, 1].min(), c[:, 0].max(), c[:, 1].max()])
    lbox = np.ascontiguousarray(lbox, dtype=np.float64)
    n = len(polylines)
    return dict(
        nlines=n, nseg=s0[-1], seg=np.ascontiguousarray(np.vstack(seg)),
        seg_line=np.concatenate(seg_line), seg_ch0=np.concatenate(ch0).astype(np.float64),
        seg_len=np.concatenate(slen).astype(np.float64), seg_last=np.concatenate(last),
        line_s0=np.asarray(s0, dtype=np.int64), lbox=lbox,
        box=(lbox[:, 0].min(), lbox[:, 1].min(), lbox[:, 2].max(), lbox[:, 3].max()),
        height=np.ascontiguousarray(heights if heights is not None else np.zeros(n),
                                    dtype=np.float64),
        capacity=np.ascontiguousarray(capacities if capacities is not None else np.zeros(n),
                                      dtype=np.float64))


def _material_table(terrain: Terrain, params: SimulationParams):
    """Kernel material list (index 0 = default) and the (ny, nx) int32 index raster."""
    mats = [params.default_material.as_kernel_dict()]
    if terrain.landcover is None or not params.materials:
        return mats, None
    classes = sorted(int(k) for k in params.materials)
    index = np.zeros(terrain.shape, dtype=np.int32)
    for i, k in enumerate(classes, start=1):
        mats.append(params.materials[k].as_kernel_dict())
        index[terrain.landcover == k] = i
    return mats, np.ascontiguousarray(index)


def simulate(terrain: Terrain, releases: Releases, params: SimulationParams | None = None, *,
             fences=None, control_lines=None, fragmentation: bool = True, seed: int = 0,
             release_start: int = 0, n_releases: int | None = None,
             keep_trajectories: int = 0, keep_fragments: int = 0, progress=None,
             splitting: Splitting | None = None) -> SimulationResult:
    """Simulate releases ``[release_start, release_start + n_releases)``.

    Parameters
    ----------
    terrain : Terrain
    releases : Releases
        Release ``k`` starts from ``releases.points[k % len(points)]``, perturbed from the
        random stream keyed by ``(seed, k)``; then every block and fragment draws from its
        own stream (docs/adr/0007), so one block's fate leaves the others' draws alone.
    params : SimulationParams, optional
    fences : list of Fence, optional
        Disabled fences (``enabled=False``) are ignored; ``fence`` in the events is the index
        into this list.
    control_lines : list of ControlLine, optional
    fragmentation : bool
        Let blocks break at impacts.
    seed : int
        0 <= seed < 2**64.
    release_start, n_releases : int
        The global release range (``n_releases`` defaults to ``len(releases.points)``).
    keep_trajectories : int
        Keep the polylines of every fragment of the first ``keep_trajectories`` releases of
        this call (display only).
    keep_fragments : int
        With ``keep_trajectories``, keep only the fragments whose id is below this (ids in
        creation order: the released block is 0, then its first break's fragments); 0 (the
        default): every fragment. A large fragmental block flies hundreds of thousands of
        particles a release: their polylines took gigabytes (display only; no other output
        changes).
    progress : callable(done, total), optional
        Called between kernel chunks.
    splitting : Splitting, optional
        Release-level splitting toward target control lines (docs/adr/0018): the result's
        ``clone_worlds`` then holds the worlds and the world of every record; estimates weigh
        each leaf world (:mod:`simulator.splitting`). None (default): off, as before.

    Returns
    -------
    SimulationResult
        Chunked runs merged with :func:`merge_results` equal the unchunked run bit for bit.
    """
    params = SimulationParams() if params is None else params
    if n_releases is None and isinstance(releases, Releases):
        n_releases = len(releases.points)
    fences, control_lines = _check_inputs(
        terrain, releases, params, fences, control_lines, seed=seed,
        release_start=release_start, n_releases=n_releases, keep_trajectories=keep_trajectories,
        keep_fragments=keep_fragments)
    if fragmentation and len(releases.volumes):
        check_fragment_count(float(np.max(releases.volumes)), params.min_fragment_volume)
    if splitting is not None:
        if not isinstance(splitting, Splitting):
            raise ParameterError(f"splitting must be a Splitting, got "
                                 f"{type(splitting).__name__}")
        splitting.validate(len(control_lines))
    active = [(i, f) for i, f in enumerate(fences) if f.enabled]
    engine = _engine(terrain, releases, params, [f for _, f in active], control_lines,
                     fragmentation=fragmentation, seed=int(seed),
                     keep_upto=int(release_start) + int(keep_trajectories),
                     keep_fragments=int(keep_fragments),
                     split=None if splitting is None else splitting.kernel_dict(
                         len(control_lines)))
    _run(engine, int(release_start), int(n_releases), progress)
    # the caller's fence indices: disabled fences had no segments
    fence_ids = np.array([i for i, _ in active], dtype=np.int32)
    return _result(engine, terrain, params, fence_ids, fragmentation=fragmentation,
                   seed=int(seed), release_start=int(release_start),
                   n_releases=int(n_releases))


def _check_inputs(terrain, releases, params, fences, control_lines, *, seed, release_start,
                  n_releases, keep_trajectories, keep_fragments=0) -> tuple[list, list]:
    """Raise :class:`ParameterError` (or :class:`TerrainError` for a source point off the
    terrain) naming the first bad argument of :func:`simulate`; return the fences and control
    lines as lists."""
    if not isinstance(terrain, Terrain):
        raise ParameterError(f"terrain must be a Terrain, got {type(terrain).__name__}")
    if not isinstance(releases, Releases):
        raise ParameterError(f"releases must be a Releases, got {type(releases).__name__}")
    if not isinstance(params, SimulationParams):
        raise ParameterError(f"params must be a SimulationParams, got {type(params).__name__}")
    params.validate()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not (
            0 <= int(seed) < 2**64):
        raise ParameterError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    for name, v in (("release_start", release_start), ("n_releases", n_releases),
                    ("keep_trajectories", keep_trajectories), ("keep_fragments", keep_fragments)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ParameterError(f"{name} must be a non-negative integer, got {v!r}")
    fences = list(fences or [])
    control_lines = list(control_lines or [])
    for f in fences:
        if not isinstance(f, Fence):
            raise ParameterError(f"fences must be Fence objects, got {type(f).__name__}")
    for c in control_lines:
        if not isinstance(c, ControlLine):
            raise ParameterError(f"control_lines must be ControlLine objects, got "
                                 f"{type(c).__name__}")
    # Source points must be on the ground.
    h = np.atleast_1d(terrain.height_at(releases.points[:, 0], releases.points[:, 1]))
    bad = np.flatnonzero(~np.isfinite(h))
    if len(bad):
        p = releases.points[bad[0]]
        raise TerrainError(f"source point {bad[0]} at ({p[0]:.2f}, {p[1]:.2f}) m is off the "
                           f"terrain (outside the DEM's cell-centre hull or over nodata)")
    return fences, control_lines


def _engine(terrain: Terrain, releases: Releases, params: SimulationParams, fences,
            control_lines, *, fragmentation: bool, seed: int,
            keep_upto: int, keep_fragments: int = 0,
            split: dict | None = None) -> _trajectory.Engine:
    """The kernel's engine for one run: the inputs as contiguous arrays and plain dicts.

    ``fences`` are the active (enabled) fences only; ``keep_upto`` is the global release index
    below which trajectories are recorded, ``keep_fragments`` the fragment id below which they
    are (0: every fragment)."""
    mats, mat_index = _material_table(terrain, params)
    x0, y0 = terrain.origin
    grid = dict(z=np.ascontiguousarray(terrain.elevation, dtype=np.float64),
                material_index=mat_index, x0=x0, y0=y0, cell_size=terrain.cell_size,
                grad_max=terrain.grad_max,
                tiles=terrain.slope_tiles(_TILE) if params.adaptive else None, tile=_TILE)
    release_volume = float(np.sum(releases.volumes))
    engine = _trajectory.Engine(
        grid=grid, materials=mats,
        params=params.kernel_dict(fragmentation, release_volume=release_volume),
        releases=releases.kernel_dict(),
        lines=_lines_dict([c.coords for c in control_lines]),
        fences=_lines_dict([f.coords for f in fences], heights=[f.height for f in fences],
                           capacities=[f.capacity_kj * 1e3 for f in fences]),
        seed=seed, keep_upto=keep_upto, keep_fragments=keep_fragments, split=split)
    engine.keep_histograms(ENERGY_BINS.kernel_layout(), HEIGHT_BINS.kernel_layout())
    return engine


def _run(engine: _trajectory.Engine, release_start: int, n_releases: int, progress) -> None:
    """Run the releases in chunks of ``_CHUNK``, calling ``progress(done, total)`` after each."""
    done = 0
    while done < n_releases:
        k = min(_CHUNK, n_releases - done)
        engine.run(release_start + done, k)
        done += k
        if progress is not None:
            progress(done, n_releases)


def _result(engine: _trajectory.Engine, terrain: Terrain, params: SimulationParams,
            fence_ids: np.ndarray, *, fragmentation: bool, seed: int, release_start: int,
            n_releases: int) -> SimulationResult:
    """The run's :class:`SimulationResult`: the kernel's records as typed arrays, its rasters
    with the deposit rasters, the kept trajectories and the work counters. ``fence_ids``
    (int32) maps the kernel's fence index to the caller's list."""
    dep_raw, cro_raw, fen_raw, pts, tidx = engine.collect()
    deposits = _cast(dep_raw, DEPOSIT_DTYPE)
    crossings = _cast(cro_raw, CROSSING_DTYPE)
    fence_events = _cast(fen_raw, FENCE_EVENT_DTYPE)
    if len(fence_events) and len(fence_ids):
        fence_events["fence"] = fence_ids[fence_events["fence"]]
    split = engine.collect_worlds()
    clone_worlds = None if split is None else CloneWorlds.from_engine(split)
    dc, dv = deposit_rasters(deposits, terrain.shape, terrain.origin, terrain.cell_size,
                             _world_weights(clone_worlds, deposits))
    rasters = dict(passages=engine.passages, reach_count=engine.reach_count,
                   max_energy=engine.max_energy, max_height=engine.max_height,
                   deposit_count=dc, deposit_volume=dv)
    trajectories = []
    if len(tidx):
        starts = list(tidx[:, 2]) + [len(pts)]
        trajectories = [pts[starts[i]:starts[i + 1]].copy() for i in range(len(tidx))]
    stats = engine.counters()
    stats["buffer_bytes"] = engine.buffer_bytes()
    if clone_worlds is not None:
        stats["clone_worlds"] = int(len(clone_worlds.worlds))
    return SimulationResult(
        deposits=deposits, crossings=crossings, fence_events=fence_events, rasters=rasters,
        release_start=release_start, n_releases=n_releases,
        transform=terrain.transform, crs=terrain.crs, trajectories=trajectories,
        trajectory_ids=np.ascontiguousarray(tidx[:, :2]) if len(tidx) else
        np.empty((0, 2), np.int64),
        stats=stats, histograms=histograms_from_engine(engine, terrain.shape),
        clone_worlds=clone_worlds,
        meta=dict(origin=terrain.origin, cell_size=terrain.cell_size,
                               seed=seed, fragmentation=bool(fragmentation),
                               tracking=params.tracking))
