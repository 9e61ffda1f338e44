"""The options of docs/adr/0021 in the Authume report and calibration, on the synthetic
quarry (``tests/simulator/helpers.py``): each block's lever scale (L1/2)/R, carried into its
release; the calibration scene and the report run the same experiment with the options on;
off, the report and the scene are today's; the calibrated ranges swap the material's
eccentricity for the share of the block's own lever."""

import json

import numpy as np
import pytest

from simulator import authume as A
from simulator import authume_calibration as AC
from simulator import calibration
from simulator.scene import scene_from_dict
from tests.simulator.helpers import synthetic_data, write_data_folder


@pytest.fixture(scope="module")
def data():
    return synthetic_data()


def test_a_blocks_lever_scale_is_half_its_longest_edge_over_its_equivalent_radius(data):
    lv = data.lever_scales(2650.0)
    radius = (0.75 * data.mass_kg / 2650.0 / np.pi) ** (1.0 / 3.0)
    np.testing.assert_allclose(lv, 0.5 * data.dims_m.max(axis=1) / radius, rtol=1e-12)
    # a cube of side a: (a / 2) / (a (3 / (4 pi))^(1/3)) = 0.806
    cube = A.AuthumeData(terrain=data.terrain, mass_kg=[2650.0], dims_m=[[1.0, 1.0, 1.0]],
                         release_point=data.release_point, release_height=6.56,
                         stops=[data.release_point])
    assert cube.lever_scales(2650.0)[0] == pytest.approx(0.5 / (3 / (4 * np.pi)) ** (1 / 3))
    assert data.releases(2650.0).levers is None
    np.testing.assert_array_equal(data.releases(2650.0, shape=True).levers, lv)


def _scene(data, tmp_path, **kw):
    folder = tmp_path / "authume"
    write_data_folder(folder, data)
    return A.calibration_scene(data, folder / A.DATA_FILES[0], folder / A.DATA_FILES[1], **kw)


def test_options_off_leave_the_scene_as_it_was(data, tmp_path):
    scene = _scene(data, tmp_path)
    assert "levers" not in scene["releases"] and "rest_stop" not in scene["params"]
    on = _scene(data, tmp_path, shape=True, rest_stop=True)
    assert on["params"]["rest_stop"] is True
    np.testing.assert_allclose(on["releases"]["levers"], data.lever_scales())


def test_the_calibration_scene_with_the_options_is_the_report_s_experiment(data, tmp_path):
    scene_dict = _scene(data, tmp_path, shape=True, rest_stop=True)
    assert json.loads(json.dumps(scene_dict)) == scene_dict
    d = A.load_authume(tmp_path / "authume")
    target = A.calibration_target(d)
    crps = calibration.scene_evaluator(scene_from_dict(scene_dict), target, repetitions=3,
                                       seed=5, weights=AC.OBJECTIVES["crps_m"])({})
    report = A.authume_report(d, events=3, seed=5, figures=False, shape=True, rest_stop=True)
    assert report["options"] == dict(shape=True, rest_stop=True, footprint_m=0.0,
                                     footprint_refine=1)
    assert crps["crps_m"] == pytest.approx(report["runs"]["library"]["crps_m"], rel=1e-9)
    off = A.authume_report(d, events=3, seed=5, figures=False)
    assert off["options"] == dict(shape=False, rest_stop=False, footprint_m=0.0,
                                  footprint_refine=1)
    assert "options (docs/adr/0021): per-block lever scales ON" in A.format_report(report)


def test_the_shape_ranges_swap_eccentricity_for_the_lever_share():
    r = AC.shape_ranges(AC.CALIBRATION_RANGES)
    assert "eccentricity@1" not in r and "eccentricity@2" not in r
    assert r["lever_share@1"] == r["lever_share@2"] == [0.0, 1.0]
    assert {k: v for k, v in r.items() if not k.startswith("lever_share")} == {
        k: v for k, v in AC.CALIBRATION_RANGES.items() if not k.startswith("eccentricity")}
    assert AC.shape_ranges({"eccentricity": [0.0, 1.0]}) == {"lever_share": [0.0, 1.0]}
