"""Terrain: bilinear heights and normals, GeoTIFF in, nodata."""

import numpy as np
import pytest
import rasterio
from affine import Affine

from simulator import Terrain, TerrainError
from simulator import _trajectory as K


def test_bilinear_between_cell_centres():
    z = np.array([[0.0, 1.0], [2.0, 5.0]])
    t = Terrain.from_array(z, origin_x=100.0, origin_y=200.0, cell_size=2.0, crs="EPSG:2056")
    # centres: (101, 199)=0, (103, 199)=1, (101, 197)=2, (103, 197)=5
    assert t.height_at(101.0, 199.0) == 0.0
    assert t.height_at(103.0, 197.0) == 5.0
    assert t.height_at(102.0, 198.0) == pytest.approx(2.0)
    assert np.isnan(t.height_at(100.5, 199.0))  # outside the centres' hull
    assert t.bounds == (100.0, 196.0, 104.0, 200.0)
    out = K._ground(t.elevation, 100.0, 200.0, 2.0, np.array([[102.0, 198.0]]))
    # dz/dx = (b + d w)/cs with b = 1, d = 2, w = 0.5 -> 1; dz/dy = -(c + d u)/cs = -1.5
    n = np.array([-1.0, 1.5, 1.0]) / np.sqrt(1 + 2.25 + 1)
    np.testing.assert_allclose(out[0, 1:], n, rtol=1e-12)


def test_plane_normal_is_exact():
    x = np.arange(10) + 0.5
    z = np.tile(30 - x * np.tan(np.radians(30)), (6, 1))
    t = Terrain.from_array(z, origin_x=0, origin_y=6, crs="EPSG:2056")
    out = K._ground(t.elevation, 0.0, 6.0, 1.0, np.array([[3.3, 2.2], [7.9, 4.1]]))
    s = np.radians(30)
    np.testing.assert_allclose(out[:, 1:], [[np.sin(s), 0, np.cos(s)]] * 2, atol=1e-12)
    assert t.grad_max == pytest.approx(np.tan(s))


def test_from_geotiff_with_nodata_and_landcover(tmp_path):
    z = np.tile(np.linspace(50, 0, 30), (20, 1)).astype("float32")
    z[:, :3] = -9999
    tr = Affine(2.0, 0, 500000.0, 0, -2.0, 5200000.0)
    path = tmp_path / "dem.tif"
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=30,
        height=20,
        count=1,
        dtype="float32",
        crs="EPSG:32632",
        transform=tr,
        nodata=-9999,
    ) as dst:
        dst.write(z, 1)
    lc = np.zeros((20, 30), dtype="int16")
    lc[:, 15:] = 2
    lpath = tmp_path / "lc.tif"
    with rasterio.open(
        lpath,
        "w",
        driver="GTiff",
        width=30,
        height=20,
        count=1,
        dtype="int16",
        crs="EPSG:32632",
        transform=tr,
    ) as dst:
        dst.write(lc, 1)
    t = Terrain.from_geotiff(path, landcover=lpath)
    assert t.crs.to_epsg() == 32632 and t.transform == tr and t.cell_size == 2.0
    assert np.isnan(t.elevation[0, 0]) and not t.valid[:, :3].any()
    assert t.landcover[0, 20] == 2
    assert np.isnan(t.height_at(500003.0, 5199990.0))
    geo = tmp_path / "geo.tif"
    with rasterio.open(
        geo,
        "w",
        driver="GTiff",
        width=30,
        height=20,
        count=1,
        dtype="float32",
        crs="EPSG:4326",
        transform=Affine(0.001, 0, 7, 0, -0.001, 46),
    ) as dst:
        dst.write(z, 1)
    with pytest.raises(TerrainError, match="geographic"):
        Terrain.from_geotiff(geo)
    nocrs = tmp_path / "nocrs.tif"
    with rasterio.open(
        nocrs, "w", driver="GTiff", width=30, height=20, count=1, dtype="float32", transform=tr
    ) as dst:
        dst.write(z, 1)
    with pytest.raises(TerrainError, match="no CRS"):
        Terrain.from_geotiff(nocrs)


def test_blocks_over_nodata_have_left_the_terrain():
    from simulator import STATUS_EXITED, Releases, SimulationParams, simulate

    z = np.tile(np.linspace(60, 0, 60), (20, 1))
    z[:, 40:] = -9999.0  # a hole down the slope
    t = Terrain.from_array(z, origin_x=0, origin_y=20, crs="EPSG:2056", nodata=-9999.0)
    r = simulate(
        t,
        Releases([[5.0, 10.0]], volumes=[1.0], height=1.0),
        SimulationParams(),
        fragmentation=False,
        seed=1,
        n_releases=5,
    )
    d = r.deposits
    assert np.all(d["status"] == STATUS_EXITED)
    assert np.all(d["x"] <= 40.0 + 1e-9)
    assert r.rasters["passages"][:, 40:].sum() == 0


def test_a_block_passing_a_fence_beside_a_nodata_cell_leaves_the_terrain():
    """The fuzzing found it: a fence on a cell edge half a cell from a nodata cell puts the
    block that passes it over undefined (bilinear) ground; it must leave, not fly on in NaN."""
    from simulator import STATUS_EXITED, Fence, Material, Releases, SimulationParams, simulate

    z = np.tile(np.arange(105.0, 99.0, -1.0), (14, 1))  # 1 m cells, 45 degrees down east
    z[11, 3] = np.nan  # the cell north-east of the fence foot
    t = Terrain.from_array(z, origin_x=0.0, origin_y=14.0, cell_size=1.0, crs="EPSG:2056")
    soft = Material(
        kna=1.0,
        knb=0.0,
        kn_max=1.0,
        et05=1.0,
        slope_var=0.0,
        aspect_var=0.0,
        energy_loss=0.0,
        rolling_friction=0.0,
    )
    p = SimulationParams(
        dt=0.005,
        stop_speed=1.0,
        max_impacts=10,
        max_time=1.0,
        default_material=soft,
        tracking="bounded",
        fragment_budget=4,
        particle_budget=8,
        min_fragment_volume=1e-3,
    )
    rel = Releases(
        [[0.6, 0.5], [0.6, 1.5], [0.6, 2.5]], volumes=[5.0], height=0.0, velocity=(9.0, 0.0, 0.0)
    )
    fence = Fence([[3.0, 0.0], [3.0, 14.0]], capacity_kj=500.0)  # 536 kJ blocks pass it, slowed
    r = simulate(t, rel, p, fences=[fence], fragmentation=False, seed=0, n_releases=3)
    d = r.deposits
    for name in ("x", "y", "z", "runout"):
        assert np.all(np.isfinite(d[name])), name
    passed = d[np.isclose(d["x"], 3.0)]
    assert len(passed) >= 1 and np.all(passed["status"] == STATUS_EXITED)
    assert len(r.fence_events) >= 1


def test_cliff_points_sample_only_the_steep_cells_the_same_way_every_time():
    # a 10 m-cell DEM: flat west half, a 60-degree face in the east half
    z = np.zeros((20, 20))
    z[:, 10:] = np.arange(10)[None, :] * 10.0 * np.tan(np.radians(60.0))
    terrain = Terrain.from_array(z, cell_size=10.0, origin_x=0.0, origin_y=200.0)
    points = terrain.cliff_points(15, min_slope_deg=55.0, seed=3)
    assert points.shape == (15, 2)
    assert (points[:, 0] > 95.0).all()  # every one east of the flat half
    np.testing.assert_array_equal(points, terrain.cliff_points(15, min_slope_deg=55.0, seed=3))
    assert len(terrain.cliff_points(10_000, min_slope_deg=55.0)) < 400  # at most the steep cells
    with pytest.raises(TerrainError, match="steeper than 70"):
        terrain.cliff_points(5, min_slope_deg=70.0)
