"""The ground a block of finite size stands on: the DEM's highest point under its footprint.

The kernel's block is a lumped mass: it touches the DEM at one point, so it cannot rest on
ground steeper than its rest angle, it falls into any hollow however narrow, and it meets a
wall with its centre. A real block rests on the highest points under it. A flat-bottomed
block whose footprint is a disc of radius ``a`` (m) stands at the height

    h_a(x) = max over |u| <= a of z(x + u)

where z is the DEM's bilinear surface (a morphological dilation of the DEM by a flat disc).
Its consequences are the geometry of a finite block: on a plane of slope beta the surface is
the same plane raised by ``a tan(beta)`` (the dynamics there do not change); a platform ends
``a`` further out at a convex edge (a bench's lip: a block whose centre is up to ``a`` past
the edge is still carried by the platform), a wall's foot moves ``a`` out (the centre stays
``a`` from the face), and a hollow narrower than ``2 a`` is bridged.

It is a RockRisk extension (docs/adr/0023), off unless a scene or a run asks for it
(``terrain.footprint: {radius: m, refine: n}`` in a scene; ``authume-report --footprint``):
one radius for every block of the run, the terrain computed once, the kernel unchanged.

The surface is computed on a grid ``refine`` times finer (its nodes on the bilinear
surface): the disc needs nodes closer than the radius. An odd refine (the default, 3) keeps
every DEM node among the fine nodes, so the DEM's heights are kept (to rounding); an even one puts
no fine node on a DEM node and rounds peaks and lips by sampling the bilinear surface
between them. The disc is a set of fine nodes: off the grid's axes it reaches a little less
than the radius (at refine 3 and a = 0.5 m on a 0.5 m DEM, 0.47 m on the diagonal). The fine
nodes in the outer half fine cell of the DEM lie off its bilinear surface (which spans its
nodes) and are nodata. Land cover is carried to the fine grid by the cell each node lies in.

What the surface is, and is not: the locus of the base of a flat-bottomed block that
translates without rotating. The kernel's point rides on it, so a block whose centre is up
to ``a`` past an edge is carried where a real one would tip over once its centre of mass
passes the edge: the support it gives at an edge is an upper bound. It also raises the
release (placed at the ground plus the release height), moves every wall face, crest and
landing point ``a`` downhill, bridges hollows narrower than ``2 a`` (less lateral spread),
and a cell's material is the one under the block's centre, not under its supporting point.
"""

from __future__ import annotations

import numpy as np

from simulator.errors import TerrainError
from simulator.terrain import Terrain

__all__ = ["footprint_terrain", "MAX_REFINE", "MAX_CELLS", "MAX_RADIUS_CELLS", "MAX_WORK"]

#: Finest refinement (nodes per DEM cell edge).
MAX_REFINE = 8
#: Largest fine grid (cells): about 5 float64 arrays of it are alive at once (0.8 GB here).
MAX_CELLS = 20_000_000
#: Largest disc radius in fine cells (the dilation loops over its (2 r + 1)^2 offsets).
MAX_RADIUS_CELLS = 24
#: Largest dilation work, fine cells x disc offsets (each a pass over the grid): about a
#: minute of one core; a scene is rebuilt on every Celery task.
MAX_WORK = 2_000_000_000


def _check(terrain: Terrain, radius: float, refine: int) -> tuple[float, int]:
    try:
        if isinstance(radius, bool):
            raise TypeError
        radius = float(radius)
    except (TypeError, ValueError):
        raise TerrainError(f"footprint radius must be a number of metres, got {radius!r}") \
            from None
    if not (np.isfinite(radius) and radius >= 0.0):
        raise TerrainError(f"footprint radius must be >= 0 m, got {radius}")
    if isinstance(refine, bool) or not isinstance(refine, (int, np.integer)) or \
            not 1 <= int(refine) <= MAX_REFINE:
        raise TerrainError(f"footprint refine must be an integer in 1..{MAX_REFINE}, got "
                           f"{refine!r}")
    refine = int(refine)
    ny, nx = terrain.shape
    if ny * nx * refine * refine > MAX_CELLS:
        raise TerrainError(f"footprint: {ny} x {nx} cells refined {refine} times is more than "
                           f"{MAX_CELLS:,} cells; use a smaller refine or clip the DEM")
    cells = radius / (terrain.cell_size / refine)
    if cells > MAX_RADIUS_CELLS:
        raise TerrainError(f"footprint radius {radius} m is {cells:.0f} fine cells; at most "
                           f"{MAX_RADIUS_CELLS} (a block is not wider than a few DEM cells)")
    work = ny * nx * refine * refine * (2 * int(cells) + 1) ** 2
    if work > MAX_WORK:
        raise TerrainError(f"footprint: {ny * nx * refine * refine:,} fine cells x a disc of "
                           f"{2 * int(cells) + 1} x {2 * int(cells) + 1} offsets is more than "
                           f"{MAX_WORK:,} steps; use a smaller radius or refine, or clip the DEM")
    return radius, refine


def _refined(terrain: Terrain, refine: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Heights (m) of the bilinear surface at the nodes of a grid ``refine`` times finer
    (NaN off the ground), and the land cover of the cell each node lies in."""
    if refine == 1:
        z = np.array(terrain.elevation, dtype=np.float64)
        lc = None if terrain.landcover is None else np.array(terrain.landcover)
        return z, lc
    cs = terrain.cell_size / refine
    x0, y0 = terrain.origin
    ny, nx = terrain.shape
    xs = x0 + (np.arange(nx * refine) + 0.5) * cs
    ys = y0 - (np.arange(ny * refine) + 0.5) * cs
    z = np.empty((ny * refine, nx * refine))
    for i, y in enumerate(ys):                     # a row at a time: bounded memory
        z[i] = terrain.height_at(xs, np.full(xs.size, y))
    lc = None
    if terrain.landcover is not None:
        rows = np.arange(ny * refine) // refine
        cols = np.arange(nx * refine) // refine
        lc = np.asarray(terrain.landcover)[rows][:, cols]
    return z, lc


def _dilate(z: np.ndarray, cell: float, radius: float) -> np.ndarray:
    """max of ``z`` over the nodes within ``radius`` (m) of each node, nodes ``cell`` m apart;
    NaN nodes stay NaN and do not count."""
    r = int(np.floor(radius / cell + 1e-9))
    finite = np.isfinite(z)
    src = np.where(finite, z, -np.inf)
    out = src.copy()
    ny, nx = z.shape
    for di in range(-r, r + 1):
        for dj in range(-r, r + 1):
            if (di == 0 and dj == 0) or (di * di + dj * dj) * cell * cell > radius * radius \
                    * (1.0 + 1e-12):
                continue
            # out[i, j] = max(out[i, j], src[i + di, j + dj]) where both are on the grid
            o = out[max(0, -di):ny - max(0, di), max(0, -dj):nx - max(0, dj)]
            np.maximum(o, src[max(0, di):ny + min(0, di), max(0, dj):nx + min(0, dj)], out=o)
    return np.where(finite, out, np.nan)


def footprint_terrain(terrain: Terrain, radius: float, refine: int = 3) -> Terrain:
    """The ground of a flat-bottomed block of footprint radius ``radius`` (m): the maximum of
    ``terrain``'s bilinear surface over a disc of that radius, on a grid ``refine`` times
    finer (module docstring). Same CRS and extent; nodata cells stay nodata; land cover
    carried along.

    Raises :class:`simulator.TerrainError` for a negative or non-finite radius, a refine
    outside 1..:data:`MAX_REFINE`, a fine grid of more than :data:`MAX_CELLS` cells or a
    disc wider than :data:`MAX_RADIUS_CELLS` fine cells."""
    radius, refine = _check(terrain, radius, refine)
    z, lc = _refined(terrain, refine)
    cell = terrain.cell_size / refine
    if radius > 0.0:
        z = _dilate(z, cell, radius)
    x0, y0 = terrain.origin
    return Terrain.from_array(np.where(np.isfinite(z), z, -9999.0), origin_x=x0, origin_y=y0,
                              cell_size=cell, crs=terrain.crs, nodata=-9999.0, landcover=lc)
