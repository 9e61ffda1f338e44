"""The terrain: a north-up DEM in a projected CRS in metres, with an optional land-cover raster.

Heights between cell centres are bilinear (thesis Fig. 4.1); the surface normal comes from the
same bilinear patch. The usable ground is the hull of the cell centres (half a cell inside the
raster's outer edge); a patch touching a nodata cell is "no ground": a block over it has left
the terrain (status ``STATUS_EXITED``).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from affine import Affine
from rasterio.crs import CRS

from simulator.errors import TerrainError

__all__ = [
    "GRID_TOLERANCE",
    "MAX_ABS_ELEVATION",
    "SAME_GRID_TOLERANCE",
    "Terrain",
    "check_grid",
    "check_same_grid",
]

#: m; a DEM height beyond this is not terrain (a nodata value left unset, a unit error).
MAX_ABS_ELEVATION = 100_000.0


def _check_crs(crs) -> CRS:
    if crs is None or crs == "":
        raise TerrainError("the DEM has no CRS: give a projected CRS in metres (e.g. 'EPSG:2056')")
    try:
        crs = CRS.from_user_input(crs)
    except Exception as exc:  # rasterio raises CRSError
        raise TerrainError(f"unreadable CRS {crs!r}: {exc}") from exc
    if crs.is_geographic or not crs.is_projected:
        raise TerrainError(
            f"the DEM's CRS {crs.to_string()} is geographic (degrees): the simulator needs a "
            "projected CRS in metres"
        )
    units = (crs.linear_units or "").lower()
    if units not in ("metre", "meter", "m", "metres", "meters"):
        raise TerrainError(
            f"the DEM's CRS {crs.to_string()} has linear units {crs.linear_units!r}: "
            "metres are required"
        )
    return crs


#: Relative tolerance of "square cells": the cell width a and height -e of a DEM's transform may
#: differ by GRID_TOLERANCE * a at most. The terrain takes a as the size of both axes, so the
#: rows of a 10 000-row DEM drift by a hundredth of a cell at most, below anything a DEM
#: resolves, while a cell size rounded when a header was written (float32: ~1e-7) still passes.
#: The site's upload checks the same rule (``risk.sites.rasters``), so a DEM it accepts is one
#: every worker simulates on.
GRID_TOLERANCE = 1e-6


def check_grid(transform: Affine) -> float:
    """The cell size of a DEM's grid, once the grid is one the terrain takes.

    Parameters
    ----------
    transform : affine.Affine
        Maps (col, row) of cell corners to (x, y), m.

    Returns
    -------
    float
        The cell size, m (the transform's ``a``).

    Raises
    ------
    TerrainError
        When the grid is rotated or sheared, not north-up (``a > 0``, ``e < 0``), or its cells
        are not square within ``GRID_TOLERANCE`` (relative).
    """
    if transform.b != 0.0 or transform.d != 0.0:
        raise TerrainError(
            f"the DEM's transform is rotated or sheared (b={transform.b}, d={transform.d}): "
            "only north-up rasters are supported"
        )
    if not (transform.a > 0.0 and transform.e < 0.0):
        raise TerrainError(
            f"the DEM must be north-up with positive cell width and negative height "
            f"(got a={transform.a} m, e={transform.e} m)"
        )
    if abs(transform.a + transform.e) > GRID_TOLERANCE * transform.a:
        raise TerrainError(
            f"the DEM's cells are not square ({transform.a} m x {-transform.e} m, a relative "
            f"difference above {GRID_TOLERANCE:g})"
        )
    return float(transform.a)


#: How far (a fraction of the DEM's cell) a land-cover raster's corner and cell sizes may lie from
#: the DEM's and still be on its grid: absolute, since coordinates are large numbers (m). The
#: terrain reads the classes cell by cell on the DEM's grid, so a thousandth of a cell moves no
#: class boundary that matters. The site's upload checks the same rule.
SAME_GRID_TOLERANCE = 1e-3


def check_same_grid(
    transform: Affine, shape: tuple[int, int], other: Affine, other_shape: tuple[int, int]
) -> None:
    """Check that a raster (a land cover) lies on a DEM's grid.

    Parameters
    ----------
    transform, shape : affine.Affine, (ny, nx)
        The DEM's transform (m) and shape (cells).
    other, other_shape : affine.Affine, (ny, nx)
        The other raster's.

    Raises
    ------
    TerrainError
        When the shapes differ, or a coefficient of the transforms differs by more than
        ``SAME_GRID_TOLERANCE`` of the DEM's cell (m).
    """
    if tuple(other_shape) != tuple(shape):
        raise TerrainError(
            f"the land-cover raster has {other_shape[1]} x {other_shape[0]} cells, the DEM "
            f"{shape[1]} x {shape[0]}: they must share the grid"
        )
    tolerance = SAME_GRID_TOLERANCE * abs(transform.a)
    if any(abs(a - b) > tolerance for a, b in zip(other[:6], transform[:6], strict=True)):
        raise TerrainError(
            f"the land-cover raster's transform {tuple(other.to_gdal())} is not the DEM's "
            f"{tuple(transform.to_gdal())} within {SAME_GRID_TOLERANCE:g} of a cell (m): they "
            "must share the grid"
        )


class Terrain:
    """A DEM on a regular north-up grid of square cells, in a projected CRS in metres.

    Parameters
    ----------
    elevation : array_like of shape (ny, nx)
        Heights, m. Row 0 is the north edge.
    transform : affine.Affine
        Maps (col, row) of cell corners to (x, y), m; north-up, square cells, no rotation.
    crs : str or rasterio.crs.CRS
        A projected CRS whose linear unit is the metre.
    nodata : float, optional
        Value marking cells without ground (NaN cells are nodata too).
    landcover : array_like of int, shape (ny, nx), optional
        Land-cover class per cell; ``SimulationParams.materials`` maps classes to materials.

    Attributes
    ----------
    elevation : ndarray of shape (ny, nx), float64
        Heights, m, with nodata cells set to NaN.
    valid : ndarray of shape (ny, nx), bool
        Cells with ground.
    """

    def __init__(self, elevation, transform: Affine, crs, nodata=None, landcover=None):
        self.crs = _check_crs(crs)
        if not isinstance(transform, Affine):
            raise TerrainError(
                f"transform must be an affine.Affine, got {type(transform).__name__}"
            )
        self.cell_size = check_grid(transform)
        self.transform = transform
        z = np.array(elevation, dtype=np.float64, copy=True)
        if z.ndim != 2:
            raise TerrainError(f"elevation must be a 2-D (ny, nx) array, got shape {z.shape}")
        if z.shape[0] < 2 or z.shape[1] < 2:
            raise TerrainError(f"the DEM needs at least 2 x 2 cells, got {z.shape}")
        self.nodata = None if nodata is None else float(nodata)
        invalid = np.isnan(z)
        if self.nodata is not None and not np.isnan(self.nodata):
            invalid |= z == self.nodata
        if np.isinf(z[~invalid]).any():
            raise TerrainError("the DEM contains infinite heights")
        if (~invalid).any():
            worst = float(np.abs(z[~invalid]).max())
            if worst > MAX_ABS_ELEVATION:
                raise TerrainError(
                    f"the DEM has a height of {worst:g} m: heights beyond "
                    f"+-{MAX_ABS_ELEVATION:g} m are not terrain (an unset nodata value?)"
                )
        if invalid.all():
            raise TerrainError("every DEM cell is nodata: there is no ground to simulate on")
        z[invalid] = np.nan
        z.setflags(write=False)
        self.elevation = z
        self.valid = ~invalid
        self.valid.setflags(write=False)
        self.landcover = None
        if landcover is not None:
            lc = np.asarray(landcover)
            if lc.shape != z.shape:
                raise TerrainError(
                    f"the land-cover raster has shape {lc.shape}, the DEM {z.shape}: "
                    "they must share the grid"
                )
            if not np.issubdtype(lc.dtype, np.integer):
                if not np.all(np.isfinite(lc)) or not np.all(lc == np.round(lc)):
                    raise TerrainError("land-cover classes must be integers")
            lc = lc.astype(np.int64)
            lc.setflags(write=False)
            self.landcover = lc
        self._grad_max = None

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def from_array(
        cls,
        elevation,
        *,
        origin_x: float,
        origin_y: float,
        cell_size: float = 1.0,
        crs="EPSG:2056",
        nodata=None,
        landcover=None,
    ) -> Terrain:
        """A terrain from an array.

        Parameters
        ----------
        elevation : array_like of shape (ny, nx)
            Heights, m; row 0 is the north edge.
        origin_x, origin_y : float
            Top-left corner of cell (0, 0), m.
        cell_size : float
            Square cell size, m.
        crs : str or CRS
            Projected CRS in metres.
        """
        if not (np.isfinite(cell_size) and cell_size > 0):
            raise TerrainError(f"cell_size must be a positive number of metres, got {cell_size}")
        if not (np.isfinite(origin_x) and np.isfinite(origin_y)):
            raise TerrainError("origin_x and origin_y must be finite (m)")
        transform = Affine(
            float(cell_size), 0.0, float(origin_x), 0.0, -float(cell_size), float(origin_y)
        )
        return cls(elevation, transform, crs, nodata=nodata, landcover=landcover)

    @classmethod
    def from_geotiff(cls, path, landcover=None, band: int = 1) -> Terrain:
        """Read a DEM GeoTIFF (and optionally a land-cover GeoTIFF on the same grid)."""
        import rasterio

        path = Path(path)
        if not path.exists():
            raise TerrainError(f"DEM file not found: {path}")
        try:
            with rasterio.open(path) as src:
                z = src.read(band).astype(np.float64)
                transform, crs, nodata = src.transform, src.crs, src.nodata
        except rasterio.errors.RasterioError as exc:
            raise TerrainError(f"cannot read the DEM {path}: {exc}") from exc
        lc = None
        if landcover is not None:
            if isinstance(landcover, (str, Path)):
                with rasterio.open(landcover) as src:
                    lc = src.read(1)
                    check_same_grid(transform, z.shape, src.transform, lc.shape)
            else:
                lc = landcover
        return cls(z, transform, crs, nodata=nodata, landcover=lc)

    # ---- geometry -----------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return self.elevation.shape

    @property
    def origin(self) -> tuple[float, float]:
        """Top-left corner (x, y) of cell (0, 0), m."""
        return float(self.transform.c), float(self.transform.f)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the raster, m."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, y0 - ny * self.cell_size, x0 + nx * self.cell_size, y0)

    @property
    def grad_max(self) -> float:
        """Largest |grad z| over all bilinear patches (dimensionless), a Lipschitz bound of
        the ground along any horizontal path; the kernel's adaptive steps rely on it."""
        if self._grad_max is None:
            z = self.elevation
            dx = np.abs(np.diff(z, axis=1)) / self.cell_size  # (ny, nx-1)
            dy = np.abs(np.diff(z, axis=0)) / self.cell_size  # (ny-1, nx)
            gx = np.fmax(dx[:-1, :], dx[1:, :])  # per patch
            gy = np.fmax(dy[:, :-1], dy[:, 1:])
            g = np.sqrt(gx * gx + gy * gy)
            self._grad_max = float(np.nanmax(g)) if np.isfinite(g).any() else 0.0
        return self._grad_max

    def slope_tiles(self, tile: int = 8) -> np.ndarray:
        """Directional slope bounds for the kernel's adaptive steps.

        Returns an array (nty, ntx, 4) of (min dz/dx, max dz/dx, min dz/dy, max dz/dy) over the
        bilinear patches of each tile of ``tile`` x ``tile`` patches and its 8 neighbours
        (dimensionless; y northwards). A step that moves at most ``tile * cell_size``
        horizontally from a point of a tile stays inside that neighbourhood, so the ground
        rises along it at most at max(grad . v_h) over the box.
        """
        key = ("tiles", tile)
        if getattr(self, "_tiles_key", None) == key:
            return self._tiles
        z = self.elevation
        inv = 1.0 / self.cell_size
        b = z[:-1, 1:] - z[:-1, :-1]  # z01 - z00
        bd = z[1:, 1:] - z[1:, :-1]  # z11 - z10
        c = z[1:, :-1] - z[:-1, :-1]  # z10 - z00
        cd = z[1:, 1:] - z[:-1, 1:]  # z11 - z01
        with np.errstate(invalid="ignore"):
            gx_lo, gx_hi = np.fmin(b, bd) * inv, np.fmax(b, bd) * inv
            gy_lo, gy_hi = -np.fmax(c, cd) * inv, -np.fmin(c, cd) * inv
        npy, npx = gx_lo.shape
        nty, ntx = -(-npy // tile), -(-npx // tile)

        def reduce(a, fn, fill):
            pad = np.full((nty * tile, ntx * tile), np.nan)
            pad[:npy, :npx] = a
            t = pad.reshape(nty, tile, ntx, tile)
            with np.errstate(invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                r = fn(fn(t, axis=3), axis=1)
            r = np.where(np.isnan(r), 0.0, r)
            # dilate over the 3 x 3 neighbourhood
            q = np.pad(r, 1, mode="edge")
            stack = [
                q[1 + di : 1 + di + nty, 1 + dj : 1 + dj + ntx]
                for di in (-1, 0, 1)
                for dj in (-1, 0, 1)
            ]
            return fn(np.stack(stack), axis=0)

        out = np.stack(
            [
                reduce(gx_lo, np.nanmin, 0),
                reduce(gx_hi, np.nanmax, 0),
                reduce(gy_lo, np.nanmin, 0),
                reduce(gy_hi, np.nanmax, 0),
            ],
            axis=-1,
        )
        self._tiles = np.ascontiguousarray(out, dtype=np.float64)
        self._tiles_key = key
        return self._tiles

    def height_at(self, x, y):
        """Bilinear ground height (m) at x, y (m, scalars or arrays); NaN off the ground."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        x0, y0 = self.origin
        cs = self.cell_size
        ny, nx = self.shape
        fx = (x - x0) * (1.0 / cs) - 0.5
        fy = (y0 - y) * (1.0 / cs) - 0.5
        j = np.floor(fx)
        i = np.floor(fy)
        j = np.where((j == nx - 1) & (fx == j), j - 1, j)
        i = np.where((i == ny - 1) & (fy == i), i - 1, i)
        ok = (j >= 0) & (i >= 0) & (j < nx - 1) & (i < ny - 1)
        ji = np.where(ok, j, 0).astype(np.int64)
        ii = np.where(ok, i, 0).astype(np.int64)
        u = fx - ji
        w = fy - ii
        z = self.elevation
        z00, z01 = z[ii, ji], z[ii, ji + 1]
        z10, z11 = z[ii + 1, ji], z[ii + 1, ji + 1]
        h = z00 + u * (z01 - z00) + w * ((z10 - z00) + u * (z00 - z01 - z10 + z11))
        h = np.where(ok, h, np.nan)
        return float(h) if h.ndim == 0 else h

    def cell_index(self, x, y):
        """(row, col) of the cells containing x, y (m); -1 outside the raster."""
        x0, y0 = self.origin
        inv = 1.0 / self.cell_size
        col = np.floor((np.asarray(x, dtype=np.float64) - x0) * inv)
        row = np.floor((y0 - np.asarray(y, dtype=np.float64)) * inv)
        ny, nx = self.shape
        ok = (col >= 0) & (row >= 0) & (col < nx) & (row < ny)
        return np.where(ok, row, -1).astype(np.int64), np.where(ok, col, -1).astype(np.int64)

    def slope_deg(self) -> np.ndarray:
        """Each cell's slope, degrees: ``atan(|grad z|)`` with the gradient by central
        differences of the DEM's heights (m) over two cells (one-sided on the raster's edges),
        ``numpy.gradient``; NaN next to nodata cells. The slope a land-cover
        ``slope_split`` reads (``simulator.materials``) and ``cliff_points`` uses. A vertical
        wall rendered as a one-cell step of height h on cells of size c reads
        ``atan(h / (2 c))`` on the two cells beside the step."""
        gy, gx = np.gradient(self.elevation, self.cell_size)
        return np.degrees(np.arctan(np.hypot(gx, gy)))

    def with_landcover(self, landcover) -> Terrain:
        """The same DEM (heights, grid, CRS, nodata) with another land-cover raster."""
        return Terrain(self.elevation, self.transform, self.crs, nodata=self.nodata,
                       landcover=landcover)

    def cliff_points(self, n: int, min_slope_deg: float = 55.0, seed: int = 0) -> np.ndarray:
        """A fixed random sample of at most ``n`` cell centres (x, y in m, shape (k, 2)) of the
        cells steeper than ``min_slope_deg`` (degrees; central differences), inside the DEM:
        release points on a real cliff. Raises ``TerrainError`` when no cell is that steep."""
        slope = self.slope_deg()
        rows, cols = np.nonzero(np.isfinite(slope) & (slope > min_slope_deg))
        if len(rows) == 0:
            raise TerrainError(f"no cell of the DEM is steeper than {min_slope_deg} degrees")
        pick = np.random.default_rng(seed).choice(len(rows), min(n, len(rows)), replace=False)
        x0, y0 = self.origin
        pts = np.column_stack(
            [x0 + (cols[pick] + 0.5) * self.cell_size, y0 - (rows[pick] + 0.5) * self.cell_size]
        )
        return pts[np.isfinite(self.height_at(pts[:, 0], pts[:, 1]))]

    def __repr__(self) -> str:
        ny, nx = self.shape
        return (
            f"Terrain({ny}x{nx} cells of {self.cell_size:g} m, {self.crs.to_string()}, "
            f"bounds={tuple(round(b, 3) for b in self.bounds)})"
        )
