"""risk.demo_terrain: the synthetic demo DEM and its vector layers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from risk.sites.demo_terrain import (
    DEMO_CRS,
    demo_dem,
    demo_extent,
    demo_fences,
    demo_frequencies,
    demo_sources,
    demo_trail,
    demo_volume_classes,
    demo_vulnerability,
    demo_zones,
)

try:  # optional: the checks below do not need it
    import shapely.geometry as shapely_geometry
except ImportError:  # pragma: no cover - depends on the environment
    shapely_geometry = None


def slope_deg(elevation: np.ndarray, cell_size: float) -> np.ndarray:
    d_row, d_col = np.gradient(elevation, cell_size)
    return np.degrees(np.arctan(np.hypot(d_row, d_col)))


# -- the DEM --------------------------------------------------------------------------------


def test_same_seed_same_array_and_another_seed_another_roughness():
    a = demo_dem(seed=11)
    b = demo_dem(seed=11)
    assert np.array_equal(a.elevation, b.elevation)
    c = demo_dem(seed=12)
    assert not np.array_equal(a.elevation, c.elevation)
    # the seed only moves the roughness, not the landforms
    assert np.abs(a.elevation - c.elevation).max() < 6.0


def test_grid_georeferencing():
    dem = demo_dem()
    elevation, origin_x, origin_y, cell_size, crs = dem  # a plain tuple too
    assert elevation.shape == (300, 200)  # 600 m north-south x 400 m west-east at 2 m
    assert elevation.dtype == np.float64 and elevation.flags.c_contiguous
    assert np.all(np.isfinite(elevation))
    assert (origin_x, origin_y, cell_size, crs) == (2_600_000.0, 1_200_600.0, 2.0, DEMO_CRS)
    assert crs == "EPSG:2056"
    xmin, ymin, xmax, ymax = demo_extent()
    assert (xmax - xmin, ymax - ymin) == (400.0, 600.0)
    assert (xmin, ymax) == (origin_x, origin_y)
    # LV95 ranges: E 2 480 000 - 2 840 000, N 1 070 000 - 1 300 000
    assert 2_480_000 < xmin < xmax < 2_840_000 and 1_070_000 < ymin < ymax < 1_300_000
    # downslope is north -> south: row 0 (north) is the highest, the last row the lowest
    assert elevation[0].mean() > elevation[-1].mean() + 200.0
    assert demo_dem(cell_size=5.0).elevation.shape == (120, 80)


def test_roughness_amplitude():
    rough = demo_dem(roughness_m=0.5).elevation
    smooth = demo_dem(roughness_m=0.0).elevation
    difference = rough - smooth
    assert difference.std() == pytest.approx(0.5, rel=1e-6)
    assert 0.3 < np.abs(difference).max() < 3.0
    assert abs(difference.mean()) < 1e-9
    # fractal, not white: neighbouring cells are strongly correlated
    assert np.corrcoef(difference[:, :-1].ravel(), difference[:, 1:].ravel())[0, 1] > 0.8


@pytest.mark.parametrize("roughness_m", [0.0, 0.5])
@pytest.mark.parametrize(
    ("zone", "low", "high"),
    [
        ("cliff", 60.0, 70.0),
        ("talus", 33.0, 37.0),
        ("gentle_runout", 10.0, 15.0),
        ("steep_runout", 28.0, 32.0),
    ],
)
def test_slopes_in_their_bands(zone, low, high, roughness_m):
    dem = demo_dem(roughness_m=roughness_m)
    slope = slope_deg(dem.elevation, dem.cell_size)[demo_zones()[zone]]
    assert slope.size > 500
    assert low <= np.median(slope) <= high
    inner = np.percentile(slope, [10, 90])
    assert low - 1.5 <= inner[0] and inner[1] <= high + 1.5


def test_cliff_height():
    dem = demo_dem(roughness_m=0.0)
    slope = slope_deg(dem.elevation, dem.cell_size)
    # along a column, the cells steeper than 50 degrees span a cliff of about 60 m
    for column in (20, 60, 100, 140, 180):
        rows = np.flatnonzero(slope[:, column] > 50.0)
        assert np.all(np.diff(rows) == 1)  # one band
        drop = dem.elevation[rows[0] - 1, column] - dem.elevation[rows[-1] + 1, column]
        assert 50.0 < drop < 70.0
    assert np.all(slope < 75.0)


def test_bad_arguments():
    with pytest.raises(ValueError, match="cell_size"):
        demo_dem(cell_size=0.0)
    with pytest.raises(ValueError, match="roughness"):
        demo_dem(roughness_m=-1.0)


# -- vector layers: plain-numpy geometry checks -----------------------------------------------


def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def segments_intersect(p1, p2, q1, q2) -> bool:
    """Closed segments p1p2 and q1q2 share a point (touching counts)."""
    d1, d2 = _cross(q1, q2, p1), _cross(q1, q2, p2)
    d3, d4 = _cross(p1, p2, q1), _cross(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0 not in (d1, d2, d3, d4):
        return True

    def on_segment(a, b, c):
        return (
            _cross(a, b, c) == 0
            and min(a[0], b[0]) <= c[0] <= max(a[0], b[0])
            and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])
        )

    return (
        on_segment(q1, q2, p1)
        or on_segment(q1, q2, p2)
        or on_segment(p1, p2, q1)
        or on_segment(p1, p2, q2)
    )


def segments(coords):
    return list(zip(coords[:-1], coords[1:], strict=True))


def is_simple_line(coords) -> bool:
    parts = segments(coords)
    for (i, a), (j, b) in itertools.combinations(enumerate(parts), 2):
        if j == i + 1:
            continue  # neighbours share a vertex
        if segments_intersect(*a, *b):
            return False
    return True


def is_simple_ring(ring) -> bool:
    parts = segments(ring)
    n = len(parts)
    for (i, a), (j, b) in itertools.combinations(enumerate(parts), 2):
        if j == i + 1 or (i == 0 and j == n - 1):
            continue
        if segments_intersect(*a, *b):
            return False
    return True


def ring_area(ring) -> float:
    x, y = np.array(ring).T
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def lines_cross(a, b) -> bool:
    return any(segments_intersect(*s, *t) for s in segments(a) for t in segments(b))


def inside_extent(coords, margin=5.0) -> bool:
    xmin, ymin, xmax, ymax = demo_extent()
    x, y = np.array(coords).T
    return bool(
        np.all(x >= xmin + margin)
        and np.all(x <= xmax - margin)
        and np.all(y >= ymin + margin)
        and np.all(y <= ymax - margin)
    )


def cell_of(dem, x, y):
    return int((dem.origin_y - y) // dem.cell_size), int((x - dem.origin_x) // dem.cell_size)


def test_geometry_checks_themselves():
    assert not is_simple_ring([(0, 0), (2, 2), (2, 0), (0, 2), (0, 0)])  # bow tie
    assert is_simple_ring([(0, 0), (2, 0), (2, 2), (0, 2), (0, 0)])
    assert not is_simple_line([(0, 0), (2, 2), (2, 0), (0, 2)])
    assert lines_cross([(0, 0), (2, 2)], [(0, 2), (2, 0)])


def test_sources_are_valid_polygons_on_the_cliff():
    dem = demo_dem(roughness_m=0.0)
    slope = slope_deg(dem.elevation, dem.cell_size)
    sources = demo_sources()
    assert 2 <= len(sources) <= 3
    assert len({s.name for s in sources}) == len(sources)
    for source in sources:
        ring = source.coords
        assert ring[0] == ring[-1] and len(ring) >= 4
        assert is_simple_ring(ring)
        assert abs(ring_area(ring)) > 500.0  # m2
        assert inside_extent(ring)
        x, y = np.mean(ring[:-1], axis=0)
        row, col = cell_of(dem, x, y)
        assert slope[row, col] > 55.0  # on the cliff face
        if shapely_geometry is not None:  # pragma: no cover
            assert shapely_geometry.Polygon(ring).is_valid
    for a, b in itertools.combinations(sources, 2):
        assert not lines_cross(a.coords, b.coords)


def test_trail_sections_below_the_sources_across_both_runouts():
    dem = demo_dem(roughness_m=0.0)
    sections = demo_trail()
    assert 8 <= len(sections) <= 12
    assert len({s.name for s in sections}) == len(sections)
    lowest_source_y = min(y for s in demo_sources() for _, y in s.coords)
    for section in sections:
        assert len(section.coords) >= 2
        assert is_simple_line(section.coords)
        assert inside_extent(section.coords)
        assert max(y for _, y in section.coords) < lowest_source_y - 100.0
        assert section.visitors_per_day > 0
        assert section.person_width_m > 0 and section.walking_speed_kmh > 0
        if shapely_geometry is not None:  # pragma: no cover
            assert shapely_geometry.LineString(section.coords).is_simple
    # one continuous trail, west to east
    for before, after in zip(sections[:-1], sections[1:], strict=True):
        assert before.coords[-1] == after.coords[0]
    whole = [p for s in sections for p in s.coords[:-1]] + [sections[-1].coords[-1]]
    assert is_simple_line(whole)
    assert np.all(np.diff([x for x, _ in whole]) > 0)
    # below the talus, and over the gentle (west) and the steep (east) runout
    zones = demo_zones()
    talus_rows = np.flatnonzero(zones["talus"].any(axis=1))
    slope = slope_deg(dem.elevation, dem.cell_size)
    for section in sections:
        for x, y in section.coords:
            row, col = cell_of(dem, x, y)
            assert row > talus_rows.max()
    west_slopes = [slope[cell_of(dem, *p)] for p in sections[0].coords + sections[1].coords]
    east_slopes = [slope[cell_of(dem, *p)] for p in sections[-1].coords + sections[-2].coords]
    assert 10.0 <= np.median(west_slopes) <= 15.0
    assert 28.0 <= np.median(east_slopes) <= 32.0
    assert len(demo_trail(n_sections=8)) == 8
    with pytest.raises(ValueError, match="n_sections"):
        demo_trail(n_sections=0)


def test_fences_between_cliff_and_trail():
    fences = demo_fences()
    assert 2 <= len(fences) <= 3
    lowest_source_y = min(y for s in demo_sources() for _, y in s.coords)
    highest_trail_y = max(y for s in demo_trail() for _, y in s.coords)
    for fence in fences:
        assert fence.height_m > 0 and fence.capacity_kj > 0
        assert is_simple_line(fence.coords)
        assert inside_extent(fence.coords)
        ys = [y for _, y in fence.coords]
        assert highest_trail_y + 20.0 < min(ys) and max(ys) < lowest_source_y - 50.0
        for section in demo_trail():
            assert not lines_cross(fence.coords, section.coords)
    for a, b in itertools.combinations(fences, 2):
        assert not lines_cross(a.coords, b.coords)


# -- tables ------------------------------------------------------------------------------------


def test_volume_classes_frequencies_and_vulnerability():
    classes = demo_volume_classes()
    assert len(classes) == 6
    # contiguous, non-overlapping, the last open
    for before, after in zip(classes[:-1], classes[1:], strict=True):
        assert before.upper_m3 == after.lower_m3
    assert classes[0].lower_m3 == 0.0 and classes[-1].upper_m3 is None
    for cls in classes:
        upper = cls.upper_m3 if cls.upper_m3 is not None else np.inf
        assert cls.representative_volumes
        assert all(cls.lower_m3 < v <= upper for v in cls.representative_volumes)
    frequencies = demo_frequencies()
    assert list(frequencies) == [c.label for c in classes]
    values = list(frequencies.values())
    assert all(v > 0 for v in values) and values == sorted(values, reverse=True)
    assert values[0] == pytest.approx(16.32)
    assert list(demo_vulnerability().values()) == [0.5, 0.9, 1.0, 1.0, 1.0, 1.0]
    assert list(demo_vulnerability()) == [c.label for c in classes]
