"""A land-cover class split by the DEM's slope (``slope_split`` of a mapping file,
``simulator.materials``; docs/adr/0022): the wall cells of a synthetic DEM move to the new
class, the flat ones stay, bad options are refused with the class and the key named."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from simulator import ParameterError, materials
from simulator.authume import calibrated_mapping
from simulator.scene import scene_from_dict
from simulator.terrain import Terrain

CELL = 0.5  # m


def wall_terrain(step_m: float = 10.0, landcover=None) -> Terrain:
    """A flat platform (z = step_m) for columns 0-9, a vertical wall rendered as a one-cell
    step between columns 9 and 10, a flat floor (z = 0) for columns 10-19; 0.5 m cells,
    12 rows. Land cover: class 2 everywhere unless given."""
    z = np.zeros((12, 20))
    z[:, :10] = step_m
    lc = np.full(z.shape, 2, dtype=np.int64) if landcover is None else landcover
    return Terrain.from_array(z, origin_x=0.0, origin_y=6.0, cell_size=CELL, landcover=lc)


def walls_mapping(deg=50.0, **extra) -> dict:
    return {"classes": {1: "rockyfor3d-soil2", 2: "rockyfor3d-soil5", 4: "rockyfor3d-soil6"},
            "slope_split": {2: {"steeper_than_deg": deg, "class": 4}}, **extra}


def test_slope_deg_is_the_central_difference_gradient_in_degrees():
    t = wall_terrain(10.0)
    s = t.slope_deg()
    # the two cells beside the step: 10 m over two cells (1 m) -> atan(10)
    assert s[5, 9] == pytest.approx(math.degrees(math.atan(10.0 / (2 * CELL))))
    assert s[5, 10] == pytest.approx(s[5, 9])
    assert np.all(s[:, :9] == 0.0) and np.all(s[:, 11:] == 0.0)


def test_the_wall_cells_move_to_the_new_class_and_the_flat_ones_stay():
    lc = np.full((12, 20), 2, dtype=np.int64)
    lc[0, :] = 1  # a row of another class across the wall: never split
    t = wall_terrain(10.0, landcover=lc)
    m = materials.load_mapping(walls_mapping(60.0))
    split = m.split_terrain(t)
    assert split is not t and t.landcover[5, 9] == 2  # the input is not changed
    assert np.all(split.landcover[1:, 9:11] == 4)
    assert np.all(split.landcover[1:, :9] == 2) and np.all(split.landcover[1:, 11:] == 2)
    assert np.all(split.landcover[0, :] == 1)
    np.testing.assert_array_equal(split.elevation, t.elevation)
    assert split.transform == t.transform and split.crs == t.crs


def test_the_threshold_is_strict_and_a_gentle_step_stays():
    # a 1 m step reads atan(1 / 1 m) = 45 deg on its two cells
    t = wall_terrain(1.0)
    assert t.slope_deg()[5, 9] == pytest.approx(45.0)
    assert np.all(materials.load_mapping(walls_mapping(45.0)).split_terrain(t).landcover == 2)
    steeper = materials.load_mapping(walls_mapping(44.9)).split_terrain(t).landcover
    assert np.all(steeper[:, 9:11] == 4) and np.sum(steeper == 4) == 24


def test_nodata_cells_are_never_split():
    z = np.zeros((12, 20))
    z[:, :10] = 10.0
    z[3, 12] = -9999.0
    t = Terrain.from_array(z, origin_x=0.0, origin_y=6.0, cell_size=CELL, nodata=-9999.0,
                           landcover=np.full(z.shape, 2))
    out = materials.load_mapping(walls_mapping()).split_terrain(t).landcover
    assert out[3, 12] == 2 and out[3, 11] == 2 and out[3, 13] == 2  # NaN slopes: not steeper
    assert out[5, 9] == 4


def test_split_by_slope_does_not_chain_and_checks_the_grid():
    lc = np.array([[1, 2, 3]])
    slope = np.array([[80.0, 80.0, 10.0]])
    rules = materials.parse_slope_split({1: {"steeper_than_deg": 60, "class": 5},
                                         2: {"steeper_than_deg": 60, "class": 5}})
    np.testing.assert_array_equal(materials.split_by_slope(lc, slope, rules), [[5, 5, 3]])
    with pytest.raises(ParameterError, match="must share the grid"):
        materials.split_by_slope(lc, slope[:, :2], rules)


def test_a_mapping_without_a_split_leaves_the_terrain_as_it_is():
    t = wall_terrain()
    m = materials.load_mapping({"classes": {2: "rockyfor3d-soil5"}})
    assert m.slope_split == () and m.split_terrain(t) is t
    shipped = Path(materials.__file__).parent / "landcover" / "authume.yaml"
    assert materials.load_mapping(shipped).slope_split == ()


def test_the_shipped_authume_walls_mapping():
    path = Path(materials.__file__).parent / "landcover" / "authume-walls.yaml"
    m = materials.load_mapping(path, known_classes=[0, 1, 2, 3])
    assert m.slope_split == (materials.SlopeSplit(2, 50.0, 4),)
    assert m.labels == {1: "rockyfor3d-soil2", 2: "rockyfor3d-soil5", 3: "rockyfor3d-soil4",
                        4: "rockyfor3d-soil6"}
    assert m.to_json()["slope_split"] == {"2": {"steeper_than_deg": 50.0, "class": 4}}


def test_known_classes_accept_the_new_class_and_refuse_an_absent_source():
    m = materials.load_mapping(walls_mapping(), known_classes=[1, 2, 3])
    assert 4 in m.classes
    source_unlisted = walls_mapping()
    del source_unlisted["classes"][2]  # class 2 on the default material, split all the same
    assert materials.load_mapping(source_unlisted, known_classes=[1, 2]).slope_split
    with pytest.raises(ParameterError, match=r"slope_split: class 2 is not in the land-cover "
                                             r"raster \(its classes: \[1, 3\]\)"):
        materials.load_mapping(source_unlisted, known_classes=[1, 3])


@pytest.mark.parametrize(
    "split, match",
    [
        ([2, 50, 4], r"slope_split: expected a mapping \{class code"),
        ({2: 50}, r"slope_split: class 2: expected \{steeper_than_deg"),
        ({"wall": {"steeper_than_deg": 50, "class": 4}}, "class 'wall' is not an integer"),
        ({2: {"steeper_than_deg": 0, "class": 4}}, r"steeper_than_deg = 0 must be in \(0, 90\)"),
        ({2: {"steeper_than_deg": 90, "class": 4}}, r"steeper_than_deg = 90 must be in \(0, 90"),
        ({2: {"steeper_than_deg": -5.0, "class": 4}}, r"must be in \(0, 90\) degrees"),
        ({2: {"steeper_than_deg": "steep", "class": 4}}, "must be a number of degrees"),
        ({2: {"steeper_than_deg": True, "class": 4}}, "must be a number of degrees"),
        ({2: {"steeper_than_deg": float("nan"), "class": 4}}, "must be a number of degrees"),
        ({2: {"steeper_than_deg": 50}}, r"exactly 'steeper_than_deg' and 'class'; missing "
                                        r"\['class'\]"),
        ({2: {"steeper_than_deg": 50, "class": 4, "to": 5}}, r"unknown \['to'\]"),
        ({2: {"steeper_than": 50, "class": 4}}, r"unknown \['steeper_than'\]; missing"),
        ({2: {"steeper_than_deg": 50, "class": "rock"}}, "class 2: 'class': land-cover class "
                                                        "'rock' is not an integer"),
        ({2: {"steeper_than_deg": 50, "class": 2}}, "must differ from the class it splits"),
        ({2: {"steeper_than_deg": 50, "class": 4}, "2": {"steeper_than_deg": 60, "class": 4}},
         "class 2 is split twice"),
        ({2: {"steeper_than_deg": 50, "class": 4}, 4: {"steeper_than_deg": 70, "class": 1}},
         r"class\(es\) \[4\] are both split and the target of a split"),
        ({2: {"steeper_than_deg": 50, "class": 5}}, "class 2 -> 5: class 5 has no material "
                                                    "under 'classes'"),
    ],
)
def test_bad_slope_splits_are_refused(split, match):
    mapping = walls_mapping()
    mapping["slope_split"] = split
    with pytest.raises(ParameterError, match=match):
        materials.load_mapping(mapping)


def test_a_bad_split_in_a_file_names_the_file(tmp_path):
    f = tmp_path / "walls.yaml"
    f.write_text("classes: {2: rockyfor3d-soil5, 4: rockyfor3d-soil6}\n"
                 "slope_split: {2: {steeper_than_deg: 95, class: 4}}\n")
    with pytest.raises(ParameterError, match=r"walls.yaml: slope_split: class 2: "
                                             r"steeper_than_deg = 95"):
        materials.load_mapping(f)


def _scene(tmp_path, split) -> dict:
    """A scene on the synthetic wall's DEM and land cover written as GeoTIFFs."""
    import rasterio

    t = wall_terrain()
    profile = dict(driver="GTiff", height=12, width=20, count=1, crs=t.crs,
                   transform=t.transform)
    with rasterio.open(tmp_path / "dem.tif", "w", dtype="float32", nodata=-9999.0,
                       **profile) as dst:
        dst.write(t.elevation.astype("float32"), 1)
    with rasterio.open(tmp_path / "lc.tif", "w", dtype="uint8", **profile) as dst:
        dst.write(t.landcover.astype("uint8"), 1)
    terrain = {"dem": "dem.tif", "landcover": "lc.tif"}
    if split is not None:
        terrain["slope_split"] = split
    return {"terrain": terrain, "releases": {"points": [[1.0, 3.0]], "volumes": [0.5]}}


def test_a_scene_splits_its_land_cover(tmp_path):
    split = {"2": {"steeper_than_deg": 50, "class": 4}}
    s = scene_from_dict(_scene(tmp_path, split), base=tmp_path)
    assert np.all(s.terrain.landcover[:, 9:11] == 4) and np.sum(s.terrain.landcover == 4) == 24
    plain = scene_from_dict(_scene(tmp_path, None), base=tmp_path)
    assert np.all(plain.terrain.landcover == 2)
    bad = _scene(tmp_path, {2: {"steeper_than_deg": 120, "class": 4}})
    with pytest.raises(ParameterError, match=r"terrain.slope_split: class 2: steeper_than_deg"):
        scene_from_dict(bad, base=tmp_path)
    no_lc = _scene(tmp_path, split)
    del no_lc["terrain"]["landcover"]
    with pytest.raises(ParameterError, match="give a landcover"):
        scene_from_dict(no_lc, base=tmp_path)


def test_a_calibrated_mapping_keeps_the_split():
    out = calibrated_mapping({"kna@4": 30.0, "et05@2": 50.0}, walls_mapping())
    assert out["slope_split"] == {2: {"steeper_than_deg": 50.0, "class": 4}}
    m = materials.load_mapping(out)
    assert m.classes[4].kna == 30.0 and m.classes[2].et05 == 50.0
    assert m.slope_split == (materials.SlopeSplit(2, 50.0, 4),)


def test_the_split_class_drives_the_simulation():
    """Blocks rolling over a 40 degree ramp inside class 2: with the ramp split to a class
    whose rolling resistance holds them (penetrable soil 0), they stop on it; without the
    split they run on to the floor."""
    from simulator.core import simulate
    from simulator.params import Releases, SimulationParams

    nx, ny = 120, 20
    x = (np.arange(nx) + 0.5) * 1.0
    z = np.where(x < 30, 60.0 - 0.2 * x, 54.0 - np.tan(np.radians(40)) * (x - 30))
    z = np.maximum(z, 0.0)
    z = np.tile(z, (ny, 1))
    t = Terrain.from_array(z, origin_x=0.0, origin_y=ny * 1.0, cell_size=1.0,
                           landcover=np.full(z.shape, 2))
    rel = Releases(np.array([[35.0, 10.0]]), volumes=[0.5], height=1.0)
    base = {"classes": {2: "rockyfor3d-soil5", 4: "rockyfor3d-soil0"}}
    split = dict(base, slope_split={2: {"steeper_than_deg": 30, "class": 4}})
    stops = {}
    for label, d in (("one", base), ("split", split)):
        m = materials.load_mapping(d)
        res = simulate(m.split_terrain(t), rel, m.apply(SimulationParams()),
                       fragmentation=False, seed=3, n_releases=20)
        stops[label] = np.median(res.deposits["x"])
    assert stops["split"] < 90.0 < stops["one"]


def test_the_authume_report_and_its_calibration_scene_split_alike(tmp_path):
    """On the synthetic quarry (tests/simulator/helpers.py), a mapping that splits the walls
    off class 2 onto a penetrable class: the report's library run and the calibration
    scene's evaluator give the same CRPS for the same events, and it differs from the
    unsplit mapping's."""
    from simulator import authume as A
    from simulator import authume_calibration as AC
    from simulator import calibration
    from tests.simulator.helpers import synthetic_data, write_data_folder

    folder = tmp_path / "authume"
    write_data_folder(folder, synthetic_data())
    data = A.load_authume(folder)
    split = {"classes": {1: "rockyfor3d-soil2", 2: "rockyfor3d-soil5", 4: "rockyfor3d-soil0"},
             "slope_split": {2: {"steeper_than_deg": 50, "class": 4}}}
    assert np.any(materials.load_mapping(split).split_terrain(data.terrain).landcover == 4)
    crps = {}
    for label, mapping in (("split", split), ("one", {"classes": split["classes"]})):
        scene_dict = A.calibration_scene(data, folder / A.DATA_FILES[0],
                                         folder / A.DATA_FILES[1], mapping=mapping)
        assert ("slope_split" in scene_dict["terrain"]) == (label == "split")
        errors = calibration.scene_evaluator(
            scene_from_dict(scene_dict), A.calibration_target(data), repetitions=3, seed=5,
            weights=AC.OBJECTIVES["crps_m"])({})
        report = A.authume_report(data, events=3, seed=5, figures=False, mapping=mapping)
        assert errors["crps_m"] == pytest.approx(report["runs"]["library"]["crps_m"], rel=1e-9)
        crps[label] = errors["crps_m"]
    assert crps["split"] != pytest.approx(crps["one"], rel=1e-6)
    labels = report["runs"]["library"]["materials"]
    assert "class 4 (class 2 steeper than 50 deg)" not in labels  # the unsplit run
