"""The ground under a block's footprint (simulator.footprint, docs/adr/0023): the maximum of the
DEM's bilinear surface over a disc, its geometry on planes, edges and hollows, the scene option,
the Authume runs that carry it, and the refusals."""

import json

import numpy as np
import pytest

from simulator import ParameterError, Terrain, TerrainError
from simulator import authume as A
from simulator.__main__ import main
from simulator.footprint import MAX_RADIUS_CELLS, MAX_REFINE, footprint_terrain
from simulator.scene import scene_from_dict
from tests.simulator.helpers import synthetic_data, write_data_folder


def _terrain(z, cs=0.5, landcover=None):
    return Terrain.from_array(np.asarray(z, dtype=np.float64), origin_x=0.0,
                              origin_y=cs * len(z), cell_size=cs, crs="EPSG:2154",
                              landcover=landcover)


def _step(nx=40, ny=9, cs=0.5, edge_col=20, high=10.0, low=0.0):
    """A platform at ``high`` m for the columns left of ``edge_col``, ``low`` m right of it."""
    z = np.full((ny, nx), low)
    z[:, :edge_col] = high
    return _terrain(z, cs)


def test_radius_zero_and_refine_one_is_the_dem_itself():
    rng = np.random.default_rng(1)
    t = _terrain(rng.uniform(0, 5, (12, 15)), landcover=rng.integers(1, 4, (12, 15)))
    same = footprint_terrain(t, 0.0, refine=1)
    np.testing.assert_array_equal(same.elevation, t.elevation)
    np.testing.assert_array_equal(same.landcover, t.landcover)
    assert same.cell_size == t.cell_size and same.origin == t.origin


def test_an_odd_refine_keeps_every_dem_node_an_even_one_does_not():
    rng = np.random.default_rng(4)
    t = _terrain(rng.uniform(0, 5, (10, 12)))
    three = footprint_terrain(t, 0.0, refine=3)
    np.testing.assert_allclose(three.elevation[1::3, 1::3], t.elevation, rtol=0, atol=1e-12)
    two = footprint_terrain(t, 0.0, refine=2)
    inner = two.elevation[1:-1, 1:-1]
    assert np.nanmax(inner) < np.max(t.elevation)       # the bilinear surface between nodes


def test_refined_nodes_lie_on_the_bilinear_surface_and_keep_the_land_cover():
    rng = np.random.default_rng(2)
    lc = rng.integers(1, 4, (10, 12))
    t = _terrain(rng.uniform(0, 5, (10, 12)), landcover=lc)
    f = footprint_terrain(t, 0.0, refine=3)
    assert f.shape == (30, 36) and f.cell_size == pytest.approx(t.cell_size / 3)
    xs = f.origin[0] + (np.arange(36) + 0.5) * f.cell_size
    ys = f.origin[1] - (np.arange(30) + 0.5) * f.cell_size
    X, Y = np.meshgrid(xs, ys)
    expect = t.height_at(X.ravel(), Y.ravel()).reshape(30, 36)
    ok = np.isfinite(expect)
    np.testing.assert_allclose(f.elevation[ok], expect[ok], rtol=0, atol=1e-12)
    assert np.all(np.isnan(f.elevation[~ok]))           # off the nodes' hull: nodata
    np.testing.assert_array_equal(f.landcover, np.repeat(np.repeat(lc, 3, 0), 3, 1))


def test_a_plane_is_raised_by_the_radius_times_its_slope_and_keeps_its_slope():
    cs, slope = 0.5, np.tan(np.radians(30.0))
    x = (np.arange(40) + 0.5) * cs
    z = np.tile(100.0 - slope * x, (12, 1))                # falling towards +x
    t = _terrain(z, cs)
    a = 1.0
    f = footprint_terrain(t, a, refine=2)
    inner = f.elevation[6:-6, 6:-6]
    lifted = footprint_terrain(t, 0.0, refine=2).elevation[6:-6, 6:-6]
    np.testing.assert_allclose(inner - lifted, a * slope, atol=1e-9)
    g = np.gradient(inner, f.cell_size, axis=1)
    np.testing.assert_allclose(g, -slope, atol=1e-9)


def test_off_the_grid_axes_the_disc_reaches_a_little_less_than_its_radius():
    """A plane falling at 30 deg to the grid's x axis, a = 0.5 m on a 0.5 m DEM refined 3
    times: the raise is between 0.9 a tan(beta) (the disc's nodes reach 0.455 m along that
    direction) and a tan(beta)."""
    cs, slope, ang = 0.5, np.tan(np.radians(25.0)), np.radians(30.0)
    ny, nx = 30, 30
    x = (np.arange(nx) + 0.5) * cs
    y = cs * ny - (np.arange(ny) + 0.5) * cs
    X, Y = np.meshgrid(x, y)
    t = _terrain(100.0 - slope * (X * np.cos(ang) + Y * np.sin(ang)), cs)
    a = 0.5
    raised = footprint_terrain(t, a, 3).elevation - footprint_terrain(t, 0.0, 3).elevation
    inner = raised[12:-12, 12:-12]
    assert np.all(inner <= a * slope + 1e-9)
    assert np.all(inner >= 0.9 * a * slope)
    assert np.ptp(inner) < 1e-9                          # the same plane, raised


def test_a_platform_reaches_one_radius_further_past_its_edge():
    """The block's centre is carried by the platform while the platform is under its
    footprint: the high ground reaches ``a`` beyond the edge's last high node."""
    t = _step()
    a = 1.0
    f = footprint_terrain(t, a, refine=2)
    row = f.elevation[9]
    x = f.origin[0] + (np.arange(row.size) + 0.5) * f.cell_size
    plain = footprint_terrain(t, 0.0, refine=2).elevation[9]
    last_high = x[plain == 10.0].max()
    on = np.isfinite(row)                         # the outer quarter cell is off the surface
    assert np.all(row[on & (x <= last_high + a + 1e-9)] == 10.0)
    assert np.all(row[on & (x > last_high + a + f.cell_size)] < 10.0)
    assert np.all(row[on] >= plain[on])                       # never below the DEM


def test_a_hollow_narrower_than_the_footprint_is_bridged_a_wider_one_is_not():
    z = np.full((9, 40), 5.0)
    z[:, 18:20] = 0.0                                         # 1 m wide at 0.5 m cells
    z[:, 30:36] = 0.0                                         # 3 m wide
    t = _terrain(z)
    f = footprint_terrain(t, 1.0, refine=2)
    row = f.elevation[9]
    x = f.origin[0] + (np.arange(row.size) + 0.5) * f.cell_size
    narrow = (x > 8.9) & (x < 10.1)
    wide = (x > 15.5) & (x < 18.0)
    assert np.all(row[narrow] == 5.0)
    assert np.min(row[wide]) == 0.0


def test_nodata_stays_nodata_and_does_not_raise_its_neighbours():
    z = np.full((10, 10), 2.0)
    z[4:6, 4:6] = np.nan
    t = _terrain(z)
    f = footprint_terrain(t, 0.5, refine=1)
    assert np.all(np.isnan(f.elevation[4:6, 4:6]))
    assert np.nanmax(f.elevation) == 2.0 and np.isfinite(f.elevation).sum() == 96


@pytest.mark.parametrize("radius, refine, msg", [
    (-0.1, 2, "radius must be >= 0"), (float("nan"), 2, "radius must be >= 0"),
    ("big", 2, "a number of metres"), (0.5, 0, "refine must be an integer"),
    (0.5, MAX_REFINE + 1, "refine must be an integer"), (0.5, 2.0, "refine must be"),
    (0.5, True, "refine must be"), (100.0, 2, f"at most {MAX_RADIUS_CELLS}"),
    (True, 2, "a number of metres")])
def test_bad_footprints_are_refused(radius, refine, msg):
    with pytest.raises(TerrainError, match=msg):
        footprint_terrain(_step(), radius, refine)


@pytest.fixture
def flat_dem(monkeypatch):
    """A flat DEM of n x n 1 m cells, with the refinement made to fail: a limit that holds
    refuses before any fine grid is built."""
    import simulator.footprint as F

    def no_allocation(*args):
        raise AssertionError("the fine grid was built before the limits were checked")

    monkeypatch.setattr(F, "_refined", no_allocation)
    return lambda n: Terrain.from_array(np.zeros((n, n), dtype=np.float32), origin_x=0.0,
                                        origin_y=float(n), cell_size=1.0, crs="EPSG:2154")


def test_an_absurd_fine_grid_is_refused_before_it_is_allocated(flat_dem):
    with pytest.raises(TerrainError, match="more than 20,000,000 cells"):
        footprint_terrain(flat_dem(1000), 0.5, refine=5)


def test_a_dilation_too_long_to_run_is_refused_before_it_starts(flat_dem):
    """Inside the cell and radius limits but too much work together (a scene is rebuilt on
    every Celery task): refused, and nothing is refined."""
    with pytest.raises(TerrainError, match="steps; use a smaller radius"):
        footprint_terrain(flat_dem(700), 4.0, refine=6)         # 17.6 M cells, 49 x 49 disc


# ---- the scene option -----------------------------------------------------------------------
def _scene(**terrain):
    synthetic = dict(crs="EPSG:2056", cell_size=1.0, width=20.0,
                     segments=[{"length": 30.0, "slope_deg": 35.0},
                               {"length": 20.0, "slope_deg": 0.0}])
    return dict(name="fp", terrain=dict(synthetic=synthetic, **terrain),
                releases=dict(points=[[2.0, 10.0]], volumes=[1.0], height=1.0))


def test_a_scene_takes_a_footprint_and_refuses_a_malformed_one():
    plain = scene_from_dict(_scene())
    fp = scene_from_dict(_scene(footprint={"radius": 0.5, "refine": 2}))
    assert fp.terrain.cell_size == pytest.approx(plain.terrain.cell_size / 2)
    np.testing.assert_array_equal(
        fp.terrain.elevation, footprint_terrain(plain.terrain, 0.5, 2).elevation)
    assert scene_from_dict(_scene(footprint={"radius": 0.5})).terrain.cell_size == \
        pytest.approx(1.0 / 3)                               # refine 3 by default
    for bad in (0.5, {"refine": 2}, {"radius": 0.5, "shape": "disc"}):
        with pytest.raises(ParameterError, match="terrain.footprint is"):
            scene_from_dict(_scene(footprint=bad))
    with pytest.raises(TerrainError, match="radius must be >= 0"):
        scene_from_dict(_scene(footprint={"radius": -1}))


# ---- Authume -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def data():
    return synthetic_data(8)


def test_authume_runs_carry_the_footprint_to_the_report_and_the_calibration_scene(data,
                                                                                tmp_path):
    on = data.with_footprint(0.5)
    assert on.footprint == (0.5, 3) and on.subset([0, 1]).footprint == (0.5, 3)
    assert data.with_footprint(0.0, 1) is data
    control = data.with_footprint(0.0)                      # the refined grid alone
    assert control.footprint == (0.0, 3) and control.terrain.shape == on.terrain.shape
    with pytest.raises(ParameterError, match="already stand on a footprint"):
        on.with_footprint(0.5)
    np.testing.assert_array_equal(on.terrain.elevation,
                                  footprint_terrain(data.terrain, 0.5, 3).elevation)
    r = A.authume_report(on, events=2, seed=3, figures=False)
    assert r["options"]["footprint_m"] == 0.5 and r["options"]["footprint_refine"] == 3
    assert "footprint (docs/adr/0023) ON, radius 0.5 m, refine 3" in A.format_report(r)
    ctl = A.authume_report(control, events=2, seed=3, figures=False)
    assert "footprint (docs/adr/0023) off (the DEM refined 3 times)" in A.format_report(ctl)
    off = A.authume_report(data, events=2, seed=3, figures=False)
    assert off["options"]["footprint_m"] == 0.0
    assert off["runs"]["library"]["crps_m"] != r["runs"]["library"]["crps_m"]   # other ground
    write_data_folder(tmp_path / "authume", data)
    scene = A.calibration_scene(on, tmp_path / "authume" / A.DATA_FILES[0],
                                tmp_path / "authume" / A.DATA_FILES[1])
    assert scene["terrain"]["footprint"] == {"radius": 0.5, "refine": 3}
    built = scene_from_dict(json.loads(json.dumps(scene)))
    np.testing.assert_allclose(built.terrain.elevation, on.terrain.elevation, equal_nan=True,
                               atol=1e-5)                     # float32 GeoTIFF
    assert "footprint" not in A.calibration_scene(data, tmp_path / "authume" / A.DATA_FILES[0],
                                                  tmp_path / "authume" / A.DATA_FILES[1])[
        "terrain"]


def test_the_cli_runs_on_a_footprint_and_refuses_a_bad_one(data, tmp_path, capsys):
    write_data_folder(tmp_path / "authume", data)
    out = tmp_path / "report"
    args = ["authume-report", "--data", str(tmp_path / "authume"), "--out", str(out),
            "--events", "2", "--no-figures"]
    assert main([*args, "--footprint", "0.5", "--footprint-refine", "3"]) == 0
    assert "footprint (docs/adr/0023) ON, radius 0.5 m, refine 3" in capsys.readouterr().out
    options = json.loads((out / "report.json").read_text())["options"]
    assert options["footprint_m"] == 0.5 and options["footprint_refine"] == 3
    bad = tmp_path / "bad"
    assert main([*args[:4], str(bad), "--footprint", "-1"]) == 2
    assert "radius must be >= 0" in capsys.readouterr().err and not bad.exists()


def test_a_calibration_on_a_footprint_evaluates_and_reports_on_it(data, tmp_path, capsys):
    """``--calibrate --footprint``: the calibration's library errors are those of the
    footprint scene (not of the DEM's), and the in-sample report says which ground it ran."""
    from simulator import authume_calibration as AC

    folder = tmp_path / "authume"
    write_data_folder(folder, data)
    kw = dict(holdout=False, ranges={"kna@2": [15.0, 25.0]}, repetitions=2,
              search={"n_lhs": 2, "refine_batches": 0, "sensitivity_points": 0})
    on = AC.calibrate_p1(A.load_authume(folder).with_footprint(0.5), folder, **kw)
    off = AC.calibrate_p1(A.load_authume(folder), folder, **kw)
    assert on["library_errors"]["crps_m"] != off["library_errors"]["crps_m"]
    out = tmp_path / "cal"
    assert main(["authume-report", "--data", str(folder), "--out", str(out), "--events", "2",
                 "--calibrate", "--repetitions", "2", "--n-lhs", "2", "--refine-batches", "0",
                 "--range", "kna@2=15:25", "--no-figures", "--footprint", "0.5"]) == 0
    assert "footprint (docs/adr/0023) ON, radius 0.5 m" in capsys.readouterr().out
    report = json.loads((out / "report_calibrated.json").read_text())
    assert report["options"]["footprint_m"] == 0.5


def test_a_split_mapping_splits_the_footprint_terrain_in_the_report_and_the_scene(data,
                                                                                 tmp_path):
    """With a mapping's slope_split, the scene (footprint first, then the split) and the
    report (the mapping's split_terrain of the footprint terrain) give the same land cover
    on the fine grid."""
    from simulator import materials

    walls = A.DEFAULT_MAPPING.parent / "authume-walls.yaml"
    write_data_folder(tmp_path / "authume", data)
    on = A.load_authume(tmp_path / "authume").with_footprint(0.5)
    scene = A.calibration_scene(on, tmp_path / "authume" / A.DATA_FILES[0],
                                tmp_path / "authume" / A.DATA_FILES[1], mapping=walls)
    built = scene_from_dict(json.loads(json.dumps(scene)))
    report_side = materials.load_mapping(walls).split_terrain(on.terrain)
    assert built.terrain.shape == on.terrain.shape
    np.testing.assert_array_equal(built.terrain.landcover, report_side.landcover)
    assert np.any(built.terrain.landcover == 4)                # the split did act
