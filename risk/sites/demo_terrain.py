"""The synthetic demo site: a DEM generated in code and its vector layers (SYNTHETIC terrain).

No package in the reachable registries ships a steep real DEM, so the demo terrain is built
here, deterministically: a 400 m (west-east) x 600 m (north-south, downslope) slope in Swiss
LV95 (EPSG:2056) coordinates, with, from north to south,

- a plateau above the cliff (8 degrees),
- a cliff band about 60 m high at 65 degrees,
- a talus at 35 degrees,
- a runout whose west half is a gentle bench (12 degrees, about 210 m long) and whose east half
  keeps falling at 30 degrees to the valley; below the bench the west half also steepens to
  30 degrees.

Small blocks that fragment on the talus stop on the gentle bench (fragmentation lowers the risk
of the western trail sections); large ones keep going on the steep east side, where their cone
of fragments widens the affected width (fragmentation raises the risk), as in the thesis's
Monasterio de Piedra case. A fractal roughness (spectral synthesis, fixed seed, about 0.5 m
RMS) is added on top. The coordinates are real LV95 numbers near the projection's origin
(2 600 000 / 1 200 000, Bern), but the terrain is not: label it synthetic wherever it is shown.

Pure functions, no Django. Coordinates in m (EPSG:2056), volumes in m3, frequencies in
events/yr, fence heights in m, capacities in kJ.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DEMO_CRS",
    "DEMO_NAME",
    "DemoDEM",
    "DemoFence",
    "DemoSection",
    "DemoSource",
    "DemoVolumeClass",
    "demo_dem",
    "demo_extent",
    "demo_fences",
    "demo_frequencies",
    "demo_sources",
    "demo_trail",
    "demo_volume_classes",
    "demo_vulnerability",
    "demo_zones",
]

DEMO_NAME = "Synthetic demo slope (generated terrain, not a real place)"
DEMO_CRS = "EPSG:2056"
DEFAULT_SEED = 20_190_416

# Extent: the north-west corner of the DEM and its size (m).
ORIGIN_X = 2_600_000.0
ORIGIN_Y = 1_200_600.0  # north edge; the south edge is ORIGIN_Y - LENGTH_M
WIDTH_M = 400.0  # west-east
LENGTH_M = 600.0  # north-south (downslope)
TOP_ELEVATION_M = 1450.0

# The downslope profile, as "s" = distance south of the north edge (m) at x = its wiggle's zero.
CLIFF_TOP_S = 50.0
CLIFF_HEIGHT_M = 60.0
PLATEAU_DEG = 8.0
CLIFF_DEG = 65.0
TALUS_DEG = 35.0
GENTLE_DEG = 12.0
STEEP_DEG = 30.0
CLIFF_TOE_S = CLIFF_TOP_S + CLIFF_HEIGHT_M / math.tan(math.radians(CLIFF_DEG))
TALUS_TOE_S = 210.0
BENCH_END_S = 420.0  # the west bench steepens to STEEP_DEG here
# The gentle (west) and steep (east) runouts meet around this x (m east of the west edge).
GENTLE_STEEP_X = 205.0
GENTLE_STEEP_SCALE_M = 25.0  # logistic scale of that transition

# Smoothing of the breaks in slope (logistic scale, m).
_CLIFF_TOP_SCALE = 1.5
_CLIFF_TOE_SCALE = 2.0
_TALUS_TOE_SCALE = 8.0
_BENCH_END_SCALE = 15.0

_HURST = 0.6  # roughness: power spectrum ~ k^-(2H + 2)
_TRAIL_S = 270.0
_FENCE_S = 185.0


class DemoDEM(NamedTuple):
    """The demo DEM, as ``simulator.Terrain.from_array`` takes it.

    Attributes
    ----------
    elevation : ndarray of shape (ny, nx), float64, m
        Row 0 is the north edge, column 0 the west edge; values at cell centres.
    origin_x, origin_y : float, m
        The top-left (north-west) corner of cell (0, 0), EPSG:2056.
    cell_size : float, m
        Square cells.
    crs : str
        ``"EPSG:2056"``.
    """

    elevation: NDArray[np.float64]
    origin_x: float
    origin_y: float
    cell_size: float
    crs: str


class DemoSource(NamedTuple):
    """A source area: a closed ring of (x, y) m in EPSG:2056 on the cliff face."""

    name: str
    coords: list[tuple[float, float]]


class DemoSection(NamedTuple):
    """A trail section: a LineString of (x, y) m, west to east, and its use."""

    name: str
    coords: list[tuple[float, float]]
    visitors_per_day: float
    person_width_m: float
    walking_speed_kmh: float


class DemoFence(NamedTuple):
    """A flexible rockfall fence: a LineString of (x, y) m, its height (m) and capacity (kJ)."""

    name: str
    coords: list[tuple[float, float]]
    height_m: float
    capacity_kj: float


class DemoVolumeClass(NamedTuple):
    """A volume class: bounds (m3, ``upper_m3`` None = open) and the volumes released (m3)."""

    label: str
    lower_m3: float
    upper_m3: float | None
    representative_volumes: tuple[float, ...]


def demo_extent() -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) of the demo DEM, m, EPSG:2056."""
    return (ORIGIN_X, ORIGIN_Y - LENGTH_M, ORIGIN_X + WIDTH_M, ORIGIN_Y)


def _offset(x_local: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """How far south (m) the cliff and talus lines lie at x (m east of the west edge)."""
    x = np.asarray(x_local, dtype=np.float64)
    return 6.0 * np.sin(2.0 * np.pi * x / 260.0) + 3.0 * np.sin(2.0 * np.pi * x / 110.0 + 1.0)


def _east_weight(x_local: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """0 on the gentle west side, 1 on the steep east side of the runout."""
    x = np.asarray(x_local, dtype=np.float64)
    return 1.0 / (1.0 + np.exp(-(x - GENTLE_STEEP_X) / GENTLE_STEEP_SCALE_M))


def _softplus(u: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.logaddexp(0.0, u)


def _ramp(s: NDArray[np.float64], at: NDArray[np.float64], scale: float) -> NDArray[np.float64]:
    """Integral from 0 to s of the logistic step at ``at`` (m): a smoothed max(0, s - at)."""
    return scale * (_softplus((s - at) / scale) - _softplus(-at / scale))


def _smooth_elevation(x_local: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smooth surface (m) at x m east of the west edge and s m south of the north edge.

    The downslope gradient is a sum of logistic steps between the slope of each unit; its
    integral in s is a sum of softplus ramps, so the surface is exact, smooth and cheap.
    """
    tan = {
        name: math.tan(math.radians(deg))
        for name, deg in (
            ("plateau", PLATEAU_DEG),
            ("cliff", CLIFF_DEG),
            ("talus", TALUS_DEG),
            ("gentle", GENTLE_DEG),
            ("steep", STEEP_DEG),
        )
    }
    offset = _offset(x_local)
    east = _east_weight(x_local)
    runout = tan["gentle"] + (tan["steep"] - tan["gentle"]) * east
    drop = (
        tan["plateau"] * s
        + (tan["cliff"] - tan["plateau"]) * _ramp(s, CLIFF_TOP_S + offset, _CLIFF_TOP_SCALE)
        + (tan["talus"] - tan["cliff"]) * _ramp(s, CLIFF_TOE_S + offset, _CLIFF_TOE_SCALE)
        + (runout - tan["talus"]) * _ramp(s, TALUS_TOE_S + offset, _TALUS_TOE_SCALE)
        + (1.0 - east)
        * (tan["steep"] - tan["gentle"])
        * _ramp(s, BENCH_END_S + offset, _BENCH_END_SCALE)
    )
    return TOP_ELEVATION_M - drop


def _roughness(
    shape: tuple[int, int], cell_size: float, seed: int, rms_m: float
) -> NDArray[np.float64]:
    """Fractal (fBm-like) roughness by spectral synthesis: zero mean, ``rms_m`` RMS, m."""
    if rms_m == 0.0:
        return np.zeros(shape)
    ny, nx = shape
    rng = np.random.default_rng(seed)
    white = rng.standard_normal(shape)
    ky = np.fft.fftfreq(ny, d=cell_size)[:, None]
    kx = np.fft.rfftfreq(nx, d=cell_size)[None, :]
    k = np.hypot(ky, kx)
    amplitude = np.zeros_like(k)
    amplitude[k > 0] = k[k > 0] ** -(_HURST + 1.0)
    field = np.fft.irfft2(np.fft.rfft2(white) * amplitude, s=shape)
    field -= field.mean()
    return field * (rms_m / field.std())


def _grid(cell_size: float) -> tuple[int, int, NDArray[np.float64], NDArray[np.float64]]:
    if not (math.isfinite(cell_size) and 0.25 <= cell_size <= 20.0):
        raise ValueError(f"cell_size must be between 0.25 and 20 m, got {cell_size!r} m")
    nx = int(round(WIDTH_M / cell_size))
    ny = int(round(LENGTH_M / cell_size))
    x_local = (np.arange(nx) + 0.5) * cell_size
    s = (np.arange(ny) + 0.5) * cell_size
    return ny, nx, x_local, s


def demo_dem(cell_size: float = 2.0, seed: int = DEFAULT_SEED, roughness_m: float = 0.5) -> DemoDEM:
    """Generate the synthetic demo DEM (deterministic: the same arguments give the same array).

    Parameters
    ----------
    cell_size : float
        Cell size, m (0.25 to 20). The grid is ``round(600 / cell_size)`` rows by
        ``round(400 / cell_size)`` columns.
    seed : int
        Seed of the roughness.
    roughness_m : float
        RMS of the fractal roughness, m (>= 0; 0 gives the smooth surface).

    Returns
    -------
    DemoDEM
        ``(elevation, origin_x, origin_y, cell_size, crs)``; elevation (ny, nx) float64 in m,
        row 0 north; origin the north-west corner, m, EPSG:2056.
    """
    if not (math.isfinite(roughness_m) and roughness_m >= 0):
        raise ValueError(f"roughness_m must be >= 0 m, got {roughness_m!r}")
    ny, nx, x_local, s = _grid(cell_size)
    elevation = _smooth_elevation(x_local[None, :], s[:, None])
    elevation = elevation + _roughness((ny, nx), cell_size, seed, roughness_m)
    return DemoDEM(
        elevation=np.ascontiguousarray(elevation, dtype=np.float64),
        origin_x=ORIGIN_X,
        origin_y=ORIGIN_Y,
        cell_size=float(cell_size),
        crs=DEMO_CRS,
    )


def demo_zones(cell_size: float = 2.0) -> dict[str, NDArray[np.bool_]]:
    """Masks (ny, nx) of the cores of the terrain units, away from the breaks in slope.

    Returns
    -------
    dict of str to ndarray of bool
        ``"cliff"`` (65 deg), ``"talus"`` (35 deg), ``"gentle_runout"`` (west bench, 12 deg),
        ``"steep_runout"`` (east, 30 deg), on the grid of :func:`demo_dem` with that cell size.
    """
    _, _, x_local, s = _grid(cell_size)
    x = x_local[None, :]
    u = s[:, None] - _offset(x)  # s measured from the wiggling cliff line
    west = x < GENTLE_STEEP_X - 4.0 * GENTLE_STEEP_SCALE_M
    east = x > GENTLE_STEEP_X + 4.0 * GENTLE_STEEP_SCALE_M
    cliff = (u > CLIFF_TOP_S + 5.0) & (u < CLIFF_TOE_S - 6.0)
    talus = (u > CLIFF_TOE_S + 12.0) & (u < TALUS_TOE_S - 35.0)
    runout = u > TALUS_TOE_S + 40.0
    return {
        "cliff": cliff,
        "talus": talus,
        "gentle_runout": runout & (u < BENCH_END_S - 60.0) & west,
        "steep_runout": runout & (u < LENGTH_M - 10.0) & east,
    }


def _to_map(x_local: float, s: float) -> tuple[float, float]:
    return (round(ORIGIN_X + x_local, 3), round(ORIGIN_Y - s, 3))


def _along(x_from: float, x_to: float, step: float, s_of_x) -> list[tuple[float, float]]:
    n = max(1, int(math.ceil((x_to - x_from) / step)))
    xs = np.linspace(x_from, x_to, n + 1)
    return [_to_map(float(x), float(s_of_x(x))) for x in xs]


def demo_sources() -> list[DemoSource]:
    """Three source areas on the cliff face, west to east (closed rings, m, EPSG:2056)."""
    sources = []
    for name, x_from, x_to in (
        ("Cliff west", 40.0, 135.0),
        ("Cliff centre", 160.0, 250.0),
        ("Cliff east", 275.0, 365.0),
    ):
        top = _along(x_from, x_to, 10.0, lambda x: CLIFF_TOP_S + 3.0 + float(_offset(x)))
        toe = _along(x_from, x_to, 10.0, lambda x: CLIFF_TOE_S - 3.0 + float(_offset(x)))
        ring = top + toe[::-1] + [top[0]]
        sources.append(DemoSource(name, ring))
    return sources


def demo_fences() -> list[DemoFence]:
    """Three flexible fences on the lower talus, between the cliff and the trail."""
    fences = []
    for name, x_from, x_to, height_m, capacity_kj in (
        ("Fence west", 25.0, 145.0, 3.0, 500.0),
        ("Fence centre", 150.0, 255.0, 4.0, 1000.0),
        ("Fence east", 260.0, 375.0, 5.0, 2000.0),
    ):
        line = _along(x_from, x_to, 10.0, lambda x: _FENCE_S + float(_offset(x)))
        fences.append(DemoFence(name, line, height_m, capacity_kj))
    return fences


def _trail_s(x_local: float) -> float:
    return _TRAIL_S + 3.0 * math.sin(2.0 * math.pi * x_local / 190.0)


def demo_trail(
    n_sections: int = 10,
    visitors_per_day: float = 1400.0,
    person_width_m: float = 0.5,
    walking_speed_kmh: float = 4.0,
) -> list[DemoSection]:
    """The hiking trail below the talus, west to east across the gentle and the steep runout.

    Parameters
    ----------
    n_sections : int
        Number of sections of equal west-east extent (1 to 40).
    visitors_per_day : float
        f_p, persons/day. The default 1400 with l_p = 0.5 m and v_p = 4 km/h gives the exposure
        of thesis table 5.4 (P(T:X) = 0.0102 for W = 0.2 m).
    person_width_m, walking_speed_kmh : float
        l_p (m) and v_p (km/h).

    Returns
    -------
    list of DemoSection
        Named ``"Trail 01"``... west to east; consecutive sections share an end point.
    """
    if int(n_sections) != n_sections or not (1 <= n_sections <= 40):
        raise ValueError(f"n_sections must be an integer from 1 to 40, got {n_sections!r}")
    x_west, x_east = 10.0, WIDTH_M - 10.0
    edges = np.linspace(x_west, x_east, int(n_sections) + 1)
    sections = []
    for index, (x_from, x_to) in enumerate(zip(edges[:-1], edges[1:], strict=True), start=1):
        coords = _along(float(x_from), float(x_to), 5.0, _trail_s)
        sections.append(
            DemoSection(
                f"Trail {index:02d}", coords, visitors_per_day, person_width_m, walking_speed_kmh
            )
        )
    return sections


def demo_volume_classes() -> list[DemoVolumeClass]:
    """Six volume classes as in thesis table 5.4; one representative block each (m3)."""
    return [
        DemoVolumeClass("<= 0.05 m3", 0.0, 0.05, (0.02,)),
        DemoVolumeClass("0.05-0.5 m3", 0.05, 0.5, (0.2,)),
        DemoVolumeClass("0.5-5 m3", 0.5, 5.0, (2.0,)),
        DemoVolumeClass("5-50 m3", 5.0, 50.0, (20.0,)),
        DemoVolumeClass("50-500 m3", 50.0, 500.0, (200.0,)),
        DemoVolumeClass("> 500 m3", 500.0, None, (1000.0,)),
    ]


def demo_frequencies() -> dict[str, float]:
    """Annual frequency N_i (events/yr) per class label: the N_i column of thesis table 5.4."""
    values = (16.32, 0.25, 3.3e-2, 4.3e-3, 5.7e-4, 8.0e-5)
    return {cls.label: n for cls, n in zip(demo_volume_classes(), values, strict=True)}


def demo_vulnerability() -> dict[str, float]:
    """Vulnerability V (0..1) of a walker per class label, as in thesis table 5.4."""
    values = (0.5, 0.9, 1.0, 1.0, 1.0, 1.0)
    return {cls.label: v for cls, v in zip(demo_volume_classes(), values, strict=True)}
