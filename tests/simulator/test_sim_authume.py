"""The Authume field-data report (simulator.authume, ``authume-report``) on a synthetic
Authume-like quarry (``tests/simulator/helpers.py``): the real data are never needed (nor
committed); the report on them is run by hand (``python -m simulator authume-report``,
docs/adr/0009)."""

import dataclasses
import json

import numpy as np
import pytest
from affine import Affine

from simulator import ParameterError, SimulationParams, Terrain, calibration, materials
from simulator import authume as A
from simulator import authume_calibration as AC
from simulator import authume_metrics as M
from simulator import authume_zones as AZ
from simulator.__main__ import main
from simulator.calibration import distribution as D
from simulator.result import DEPOSIT_DTYPE
from tests.simulator.helpers import CS, X0, Y0, synthetic_data, write_data_folder


@pytest.fixture(scope="module")
def data():
    return synthetic_data()


# ---- the experiment -------------------------------------------------------------------------
def test_release_model(data):
    c = data.drop_corners()
    assert c.shape == (4, 2)
    np.testing.assert_allclose(c.mean(axis=0), data.release_point)
    np.testing.assert_allclose(np.ptp(c, axis=0), [A.DROP_SQUARE, A.DROP_SQUARE])
    np.testing.assert_allclose(data.volumes(2500.0), data.mass_kg / 2500.0)
    rel = data.releases(2650.0)
    np.testing.assert_allclose(rel.points, c)
    np.testing.assert_allclose(rel.volumes, data.mass_kg / 2650.0)
    assert rel.height == 6.56 and rel.jitter == A.JITTER and rel.velocity == (0.0, 0.0, 0.0)
    assert data.bounding_box_density() == pytest.approx(
        np.median(data.mass_kg / np.prod(data.dims_m, axis=1))
    )


def test_bad_experiment():
    d = synthetic_data(4)
    with pytest.raises(ParameterError, match="must match"):
        A.AuthumeData(
            terrain=d.terrain,
            mass_kg=d.mass_kg,
            dims_m=d.dims_m[:3],
            release_point=d.release_point,
            release_height=6.56,
            stops=d.stops,
        )
    with pytest.raises(ParameterError, match="mass must be > 0"):
        A.AuthumeData(
            terrain=d.terrain,
            mass_kg=-d.mass_kg,
            dims_m=d.dims_m,
            release_point=d.release_point,
            release_height=6.56,
            stops=d.stops,
        )


# ---- the report -----------------------------------------------------------------------------
def test_report_on_a_synthetic_quarry(data, tmp_path):
    r = A.authume_report(data, events=4, seed=3, out=tmp_path)
    assert list(r["runs"]) == ["current defaults", "library"]
    assert r["blocks"] == data.n_blocks and r["events"] == 4
    fp = r["field"]
    assert fp["p50"] == pytest.approx(np.median(data.field_runout))
    assert fp["ks_critical"] == pytest.approx(D.ks_critical_value(data.n_blocks))
    for run in r["runs"].values():
        p = run["percentiles"]
        assert 0.0 < p["p10"] <= p["p50"] <= p["p90"]
        assert np.isfinite(run["epsilon_runout"]) and run["epsilon_runout"] >= 0.0
        assert sum(run["status"].values()) == run["blocks"] == 4 * data.n_blocks
        assert sum(run["pit"]["histogram"]) == data.n_blocks
        assert sum(z["count"] for z in run["zones"].values()) + run["outside"] == run["blocks"]
    lib = r["runs"]["library"]
    assert (
        lib["materials"]["class 2 (hard ground (rock wall, compacted floor))"] == "rockyfor3d-soil5"
    )
    assert sum(lib["stops_by_zone"].values()) == lib["blocks"]
    assert r["runs"]["current defaults"]["stops_by_zone"] is None  # no land cover
    for name in ("runout_cdf.png", "pit.png", "stops_hillshade.png", "report.json", "report.txt"):
        assert (tmp_path / name).stat().st_size > 0
    for name in ("runout_cdf.png", "pit.png", "stops_hillshade.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((tmp_path / "report.json").read_text()) == json.loads(json.dumps(r))
    text = (tmp_path / "report.txt").read_text()
    assert "field: " in text and "library:" in text and "epsilon (Eq. 4.21)" in text
    assert "KS 95 % critical value for n = 12" in text and "PIT per block" in text


def test_report_metrics_are_the_distribution_functions_and_the_verdicts_follow(data):
    """Every figure of a run recomputed from its stops with simulator.calibration.distribution,
    and every verdict from the figures and the targets."""
    r = A.authume_report(data, events=5, seed=4, figures=False)
    f = r["field"]
    fr = data.field_runout
    u = D.fall_line(data.release_point, data.stops)
    np.testing.assert_allclose(f["fall_line"], u)
    assert f["lateral_sd"] == pytest.approx(D.across_scatter(data.stops, data.release_point, u))
    assert f["intervals"]["p50"] == D.quantile_interval(fr, 0.5)
    # the synthetic field: half the stops on the bench, half on the floor
    half = data.n_blocks // 2
    assert {k: v["count"] for k, v in f["zones"].items()} == dict(slope=0, bench=half,
                                                                  floor=data.n_blocks - half)
    # Bonferroni over the three zones: each interval at 1 - 0.05 / 3 (z = 2.394)
    assert M.ZONE_Z == pytest.approx(2.3940, abs=1e-4)
    assert f["zones"]["bench"]["interval"] == list(D.wilson_interval(half, data.n_blocks,
                                                                     z=M.ZONE_Z))
    assert f["zone_confidence"] == pytest.approx(1 - 0.05 / 3)
    t = data.terrain
    run = A._run(data, materials.load_mapping(A.DEFAULT_MAPPING).apply(SimulationParams()),
                 t, events=5, seed=4, density=A.DENSITY, field=f)
    lib = r["runs"]["library"]
    assert lib["ks"] == pytest.approx(D.ks_distance(run["runout"], fr), rel=1e-12)
    crps = np.mean([D.crps_ensemble(e, y) for e, y in zip(run["ensembles"], fr, strict=True)])
    assert lib["crps_m"] == pytest.approx(crps, rel=1e-12)
    assert [len(e) for e in run["ensembles"]] == [5] * data.n_blocks
    pit = D.pit_values(run["ensembles"], fr, seed=0)
    assert lib["pit"]["histogram"] == D.pit_histogram(pit).tolist()
    assert lib["pit"]["outer_share"] == D.outer_share(pit)
    xy = np.stack([run["x"], run["y"]], axis=1)
    assert lib["lateral_ratio"] == pytest.approx(
        D.across_scatter(xy, data.release_point, u) / f["lateral_sd"], rel=1e-12)
    zones = AZ.classify_zones(t, run["x"], run["y"], f["zone_levels"])
    for k in AZ.ZONES:
        share = float(np.mean(zones == k))
        assert lib["zones"][k]["share"] == pytest.approx(share)
        lo, hi = f["zones"][k]["interval"]
        assert lib["zones"][k]["inside"] == (lo <= share <= hi)
    # the size check: the field's rho of runout on mass against each event's (docs/adr/0019)
    events = np.stack(run["ensembles"], axis=1)
    assert lib["size_dependence"] == D.size_dependence(events, data.mass_kg, fr)
    assert lib["size_dependence"]["field"] == pytest.approx(D.rank_correlation(fr, data.mass_kg))
    assert "size dependence (Spearman rho of runout on mass" in A.format_report(r)
    for run in r["runs"].values():
        ok = run["within_targets"]
        assert set(ok) == {"p50", "spread", "ks", "lateral"}
        spread = (run["percentiles"]["p90"] - run["percentiles"]["p10"]) / f["spread"]
        assert run["spread_ratio"] == pytest.approx(spread)
        assert ok["spread"] == (0.67 <= spread <= 1.5)
        assert ok["p50"] == (abs(run["percentiles"]["p50"] / f["p50"] - 1) <= 0.15)
        assert ok["ks"] == (run["ks"] < f["ks_critical"])
        assert ok["lateral"] == (0.5 <= run["lateral_ratio"] <= 2.0)
        c = M.calibrated_verdicts(run)
        assert c == dict(p50=abs(run["p50_error"]) <= 0.10,
                         spread=0.8 <= spread <= 1.25, ks=run["ks"] <= 0.15,
                         zones=all(z["inside"] for z in run["zones"].values()))


def test_a_report_whose_field_is_its_own_simulation_meets_the_targets():
    """Field stops drawn from the simulation itself (block i from drop corner i % 4, as the
    report's events cycle the corners), judged on 20 other events: the median, KS and lateral
    targets are met and the PIT is not U-shaped. (The spread ratio is not asserted: on this
    bench / floor quarry p10 falls in the gap between the two platforms for some draws.)"""
    from simulator import Material

    big = synthetic_data(40)
    n = big.n_blocks
    run = A._run(big, SimulationParams(default_material=Material()), big.terrain, events=4,
                 seed=9, density=A.DENSITY)
    k = np.arange(n) % 4 * n + np.arange(n)
    same = dataclasses.replace(big, stops=np.stack([run["x"][k], run["y"][k]], axis=1))
    r = A.authume_report(same, events=20, seed=10, figures=False)
    cur = r["runs"]["current defaults"]
    ok = cur["within_targets"]
    assert ok["p50"] and ok["ks"] and ok["lateral"], cur
    assert 0.8 < cur["lateral_ratio"] < 1.25
    assert cur["pit"]["shape"] != "U (too narrow)"


def test_epsilon_is_thesis_eq_4_21_on_the_runout_curve(data):
    """One event whose 'field' stops are the simulated ones: epsilon 0, same percentiles; and
    with other stops, the value calibration.epsilon gives by hand."""
    from simulator import Material, SimulationParams

    t = data.terrain
    flat = Terrain(t.elevation, t.transform, t.crs)
    run = A._run(
        data,
        SimulationParams(default_material=Material()),
        flat,
        events=1,
        seed=7,
        density=A.DENSITY,
    )
    same = A.AuthumeData(
        terrain=t,
        mass_kg=data.mass_kg,
        dims_m=data.dims_m,
        release_point=data.release_point,
        release_height=6.56,
        stops=np.stack([run["x"], run["y"]], axis=1),
    )
    r = A.authume_report(same, events=1, seed=7)
    cur = r["runs"]["current defaults"]
    assert cur["epsilon_runout"] == 0.0
    assert cur["percentiles"] == pytest.approx({k: r["field"][k] for k in ("p10", "p50", "p90")})
    by_hand = calibration.epsilon(
        calibration.ecdf_curve(run["runout"]), calibration.ecdf_curve(data.field_runout)
    )
    assert run["epsilon_runout"] == pytest.approx(by_hand, rel=1e-12)


def test_report_mapping_option(data):
    r = A.authume_report(
        data, events=2, mapping={"classes": {1: "rockyfor3d-soil0", 2: "rockyfor3d-soil0"}}
    )
    lib = r["runs"]["library"]
    assert lib["materials"]["class 1 (vegetated slope)"] == "rockyfor3d-soil0"
    # a penetrable ground everywhere: every block stops on the slope where it lands
    assert lib["percentiles"]["p90"] < 8.0
    with pytest.raises(ParameterError, match="class 1: unknown material"):
        A.authume_report(data, events=1, mapping={"classes": {1: "granite"}})
    with pytest.raises(ParameterError, match="events must be >= 1"):
        A.authume_report(data, events=0)


# ---- reading the data -----------------------------------------------------------------------
def test_load_from_files(data, tmp_path):
    write_data_folder(tmp_path / "authume", data)
    got = A.load_authume(tmp_path / "authume")
    np.testing.assert_allclose(got.mass_kg, data.mass_kg)
    np.testing.assert_allclose(got.dims_m, data.dims_m)
    np.testing.assert_allclose(got.stops, data.stops)
    assert got.release_point == pytest.approx(data.release_point)
    assert got.release_height == 6.56
    np.testing.assert_array_equal(got.terrain.landcover, data.terrain.landcover)
    assert got.terrain.transform == Affine(CS, 0, X0, 0, -CS, Y0)
    np.testing.assert_allclose(got.field_runout, data.field_runout)


def test_load_errors(data, tmp_path):
    with pytest.raises(FileNotFoundError, match="Authume data not found at .*nowhere"):
        A.load_authume(tmp_path / "nowhere")
    write_data_folder(tmp_path / "two", data, release_x=data.release_point[0] + 5.0)
    with pytest.raises(ParameterError, match="different release_x"):
        A.load_authume(tmp_path / "two")


def test_default_data_dir_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("ROCKRISK_AUTHUME_DATA", str(tmp_path))
    assert A.default_data_dir() == tmp_path


# ---- the command line -------------------------------------------------------------------------
def test_cli_skips_cleanly_without_data(tmp_path, capsys):
    missing = tmp_path / "no-data"
    assert main(["authume-report", "--data", str(missing), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"skipped: data not found at {missing}")
    assert not (tmp_path / "o").exists()


def test_cli_runs_on_a_data_folder(data, tmp_path, capsys):
    write_data_folder(tmp_path / "authume", data)
    out = tmp_path / "report"
    assert (
        main(
            [
                "authume-report",
                "--data",
                str(tmp_path / "authume"),
                "--out",
                str(out),
                "--events",
                "2",
                "--seed",
                "4",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "current defaults" in text and "library" in text
    r = json.loads((out / "report.json").read_text())
    assert r["events"] == 2 and r["seed"] == 4
    assert (out / "runout_cdf.png").exists() and (out / "stops_hillshade.png").exists()


# ---- the calibration on P1 (scripts/calibrate_authume.py) ------------------------------------
def _scene(data, tmp_path):
    folder = tmp_path / "authume"
    write_data_folder(folder, data)
    return A.calibration_scene(data, folder / A.DATA_FILES[0], folder / A.DATA_FILES[1])


def test_parameters_per_land_cover_class_reach_only_their_class():
    from simulator import Material, SimulationParams, materials

    params = materials.load_mapping(A.DEFAULT_MAPPING).apply(SimulationParams())
    out = calibration.apply_parameters(
        params, {"rolling_friction@2": 0.33, "kna@2": 25.0, "slope_var@7": 0.3, "et05": 20.0}
    )
    assert out.materials[2] == dataclasses.replace(
        params.materials[2], rolling_friction=0.33, kna=25.0, et05=20.0
    )
    assert out.materials[1] == dataclasses.replace(params.materials[1], et05=20.0)
    # a class without its own material starts from the default one
    assert out.materials[7] == dataclasses.replace(
        params.default_material, slope_var=0.3, et05=20.0
    )
    assert out.default_material == dataclasses.replace(params.default_material, et05=20.0)
    assert params.materials[2].rolling_friction == 0.2  # the input is not changed
    space = calibration.ParameterSpace({"rolling_friction@2": [0.0, 0.4], "kna": [10, 30]})
    assert space.names == ["kna", "rolling_friction@2"]
    for bad, message in [
        ({"dt@2": [0.001, 0.01]}, "only Material fields"),
        ({"kna@two": [10, 30]}, "integer code"),
        ({"grip@2": [0, 1]}, "only Material fields"),
    ]:
        with pytest.raises(ParameterError, match=message):
            calibration.ParameterSpace(bad)
    with pytest.raises(ParameterError, match="unknown calibration parameters"):
        calibration.apply_parameters(params, {"grip": 1.0})
    with pytest.raises(ParameterError, match="rolling_friction = 3.0 must be <= 2"):
        calibration.apply_parameters(params, {"rolling_friction@1": 3.0})
    assert Material().rolling_friction == 0.2


def test_the_calibration_scene_is_the_report_s_experiment(data, tmp_path):
    """The evaluator on the calibration scene (no fragmentation, runouts from the release
    point) gives the report's epsilon for the same events."""
    from simulator.scene import scene_from_dict

    scene_dict = _scene(data, tmp_path)
    assert json.loads(json.dumps(scene_dict)) == scene_dict  # a CalibrationRun.scene
    data = A.load_authume(tmp_path / "authume")  # the terrain as the scene reads it (float32)
    scene = scene_from_dict(scene_dict)
    target = A.calibration_target(data)
    np.testing.assert_allclose(target.curves["runout"][0], np.unique(data.field_runout))
    evaluate = calibration.scene_evaluator(
        scene, target, repetitions=3, seed=5, weights=A.RUNOUT_WEIGHTS
    )
    errors = evaluate({})
    report = A.authume_report(data, events=3, seed=5, figures=False)
    assert errors["objective"] == errors["runout"]
    assert errors["runout"] == pytest.approx(report["runs"]["library"]["epsilon_runout"], rel=1e-9)
    # the errors by distribution: the report's KS and CRPS per block on the same events
    assert errors["crps_m"] == pytest.approx(report["runs"]["library"]["crps_m"], rel=1e-9)
    assert errors["ks"] == pytest.approx(report["runs"]["library"]["ks"], rel=1e-9)
    crps = calibration.scene_evaluator(
        scene, target, repetitions=3, seed=5, weights=AC.OBJECTIVES["crps_m"]
    )({})
    assert crps["objective"] == crps["crps_m"] == errors["crps_m"]
    # the median and spread criteria are the report's p50 error and spread ratio
    lib = report["runs"]["library"]
    assert errors["p50_rel"] == pytest.approx(abs(lib["p50_error"]), rel=1e-9)
    assert errors["spread_log"] == pytest.approx(abs(np.log(lib["spread_ratio"])), rel=1e-9)
    tgt = calibration.scene_evaluator(
        scene, target, repetitions=3, seed=5, weights=AC.OBJECTIVES["targets"]
    )({})
    assert tgt["objective"] == pytest.approx(
        errors["ks"] / 0.15 + errors["p50_rel"] / 0.10 + errors["spread_log"] / np.log(1.25),
        rel=1e-12)
    # without runout_from, runouts are from each block's own (jittered) drop corner
    del scene.run["runout_from"]
    moved = calibration.scene_evaluator(
        scene, target, repetitions=3, seed=5, weights=A.RUNOUT_WEIGHTS
    )({})
    assert moved["runout"] != pytest.approx(errors["runout"], rel=1e-6)
    # fragmentation follows the scene's run settings: off, every block stays whole
    assert errors["fragments"] == data.n_blocks


def test_a_calibration_on_the_synthetic_quarry_writes_a_calibrated_mapping(data, tmp_path):
    from simulator import materials
    from simulator.scene import scene_from_dict

    scene = scene_from_dict(_scene(data, tmp_path))
    data = A.load_authume(tmp_path / "authume")
    target = A.calibration_target(data)
    ranges = {"rolling_friction@2": [0.0, 0.6], "kna@2": [12.0, 30.0]}
    settings = calibration.SearchSettings(
        n_lhs=4, refine_batches=1, population=4, sensitivity_points=0
    )
    evaluate = calibration.scene_evaluator(
        scene, target, repetitions=3, seed=2, weights=A.RUNOUT_WEIGHTS
    )
    out = calibration.calibrate(evaluate, ranges, settings)
    assert out["n_evaluations"] == 8 and set(out["best_parameters"]) == set(ranges)
    best = out["best_parameters"]
    assert out["best_epsilons"]["objective"] == min(h["objective"] for h in out["history"])
    mapping = A.calibrated_mapping(best)
    assert mapping["classes"][2] == {
        "material": "rockyfor3d-soil5",
        "overrides": {"rolling_friction": best["rolling_friction@2"], "kna": best["kna@2"]},
    }
    assert mapping["classes"][1] == "rockyfor3d-soil2" and mapping["default"] == "rockrisk-default"
    path = tmp_path / "calibrated.yaml"
    import yaml

    path.write_text(yaml.safe_dump(mapping))
    resolved = materials.load_mapping(path)
    assert resolved.classes[2].rolling_friction == best["rolling_friction@2"]
    assert (
        resolved.classes[2].rolling_roughness == materials.get("rockyfor3d-soil5").rolling_roughness
    )
    # the calibrated set scores on the report what it scored in the search (same events)
    out_dir = tmp_path / "report"
    r = A.authume_report(data, events=3, seed=2, calibrated=path, out=out_dir)
    run = r["runs"]["calibrated"]
    assert run["epsilon_runout"] == pytest.approx(out["best_epsilons"]["runout"], rel=1e-9)
    assert run["crps_m"] == pytest.approx(out["best_epsilons"]["crps_m"], rel=1e-9)
    assert run["ks"] == pytest.approx(out["best_epsilons"]["ks"], rel=1e-9)
    # a mapping from a file: how many of these blocks it was fitted on is unknown, so its
    # verdicts are read as an in-sample fit, never as a validation
    assert "within_targets" not in run and "held_out_validation" not in run
    assert run["in_sample_fit"]["fitted_blocks"] is None
    assert run["in_sample_fit"]["uncalibrated_targets"] == M.verdicts(run)
    assert run["in_sample_fit"]["calibrated_targets"] == {
        "p50": abs(run["percentiles"]["p50"] / r["field"]["p50"] - 1) <= 0.10,
        "spread": 0.8 <= run["spread_ratio"] <= 1.25,
        "ks": run["ks"] <= 0.15,
        "zones": all(z["inside"] for z in run["zones"].values()),
    }
    for name in ("runout_cdf_calibrated.png", "pit_calibrated.png",
                 "stops_hillshade_calibrated.png"):
        assert (out_dir / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (out_dir / "report_calibrated.txt").read_text()
    assert text.startswith("Authume P1, calibrated")
    assert "calibrated targets (in-sample fit): p50" in text and "IN-SAMPLE FIT" in text
    with pytest.raises(ParameterError, match="only Material fields map"):
        A.calibrated_mapping({"dt": 0.01})


def test_cli_calibrated_mode(data, tmp_path, capsys):
    write_data_folder(tmp_path / "authume", data)
    mapping = tmp_path / "calibrated.yaml"
    mapping.write_text(
        "classes:\n  2: {material: rockyfor3d-soil5, overrides: {rolling_friction: 0.35}}\n"
    )
    out = tmp_path / "report"
    args = ["authume-report", "--data", str(tmp_path / "authume"), "--out", str(out)]
    assert main([*args, "--events", "2", "--calibrated", str(mapping)]) == 0
    text = capsys.readouterr().out
    assert "Authume P1, calibrated" in text and "calibrated targets (in-sample fit): p50" in text
    r = json.loads((out / "report_calibrated.json").read_text())
    assert list(r["runs"]) == ["current defaults", "library", "calibrated"]
    hard = "class 2 (hard ground (rock wall, compacted floor))"
    assert (
        r["runs"]["calibrated"]["materials"][hard]
        == "rockyfor3d-soil5 + overrides (rolling_friction)"
    )
    assert (out / "runout_cdf_calibrated.png").exists() and not (out / "report.json").exists()


def test_the_distribution_criteria_need_measured_blocks(data, tmp_path):
    from simulator.scene import scene_from_dict

    scene = scene_from_dict(_scene(data, tmp_path))
    target = A.calibration_target(data)
    assert calibration.Target.from_json(target.to_json()).block_runouts == pytest.approx(
        data.field_runout.tolist())
    bare = calibration.Target.from_json({**target.to_json(), "block_runouts": None})
    assert bare.block_runouts is None
    with pytest.raises(ParameterError, match="need a target with measured runouts per block"):
        calibration.scene_evaluator(scene, bare, repetitions=1, seed=0,
                                    weights=AC.OBJECTIVES["ks"])({})
    errors = calibration.scene_evaluator(scene, bare, repetitions=1, seed=0,
                                         weights=A.RUNOUT_WEIGHTS)({})
    assert "crps_m" not in errors and np.isfinite(errors["objective"])
    with pytest.raises(ParameterError, match="block_runouts"):
        calibration.Target.from_json({**target.to_json(), "block_runouts": ["x"]})
    # fragments are not blocks
    with pytest.raises(ParameterError, match="whole blocks"):
        calibration.block_ensembles(_fragments(), 2)


def _fragments():
    d = np.zeros(2, dtype=DEPOSIT_DTYPE)
    d["generation"] = 1
    return d


# ---- the zones ------------------------------------------------------------------------------
def test_zones_from_the_walls_of_a_synthetic_quarry(data):
    """helpers.quarry: a 30 degree slope to 14 m, a 10 m wall, a bench to 21 m, a 6 m wall,
    the floor; the fall line straight down (-y)."""
    t = data.terrain
    walls = AZ.quarry_walls(t, data.release_point, (0.0, -1.0))
    assert [round(w["drop_m"]) for w in walls] == [10, 6]
    top = 40.0 - 14.0 * np.tan(np.radians(30.0))
    assert walls[0]["mid_z"] == pytest.approx(top - 5.0, abs=0.1)
    assert walls[1]["mid_z"] == pytest.approx(top - 13.0, abs=0.1)
    levels = AZ.zone_levels(t, data.release_point, (0.0, -1.0))
    x0 = data.release_point[0]
    # distances from the north edge: slope 5 and 12 m, bench 16 and 20.5 m, floor 23 and 50 m
    d = np.array([5.0, 12.0, 16.0, 20.5, 23.0, 50.0, 500.0])
    zones = AZ.classify_zones(t, np.full(d.size, x0), Y0 - d, levels)
    assert zones.tolist() == ["slope", "slope", "bench", "bench", "floor", "floor", "outside"]
    assert AZ.zone_counts(zones) == dict(slope=2, bench=2, floor=2, outside=1)
    # a slope without walls cannot be split
    plane = Terrain.from_array(
        np.tile(40.0 - np.arange(60)[:, None] * 0.25, (1, 20)), origin_x=X0, origin_y=Y0,
        cell_size=CS, crs="EPSG:2154")
    with pytest.raises(ParameterError, match="crosses 0 wall"):
        AZ.zone_levels(plane, (X0 + 5.0, Y0 - 2.0), (0.0, -1.0))


# ---- the calibration by distribution with a held-out half ------------------------------------
def test_holdout_split_alternates_by_mass_rank(data):
    cal_idx, held = AC.holdout_split(data)
    assert sorted([*cal_idx, *held]) == list(range(data.n_blocks))
    assert len(cal_idx) == (data.n_blocks + 1) // 2
    ranks = np.argsort(np.argsort(data.mass_kg, kind="stable"), kind="stable")
    assert set(ranks[cal_idx] % 2) == {0} and set(ranks[held] % 2) == {1}
    sub = data.subset(held)
    np.testing.assert_array_equal(sub.mass_kg, data.mass_kg[held])
    np.testing.assert_array_equal(sub.stops, data.stops[held])
    with pytest.raises(ParameterError, match="block indices"):
        data.subset([data.n_blocks])
    assert AC.parse_range("latent_sigma=0:0.5") == ("latent_sigma", [0.0, 0.5])
    with pytest.raises(ParameterError, match="NAME=LOW:HIGH"):
        AC.parse_range("kna@2=12")


def test_calibrate_on_one_half_and_report_the_other(data, tmp_path):
    folder = tmp_path / "authume"
    write_data_folder(folder, data)
    data = A.load_authume(folder)
    ranges = {"rolling_friction@2": [0.0, 0.6], "stop_speed": [0.2, 0.6]}
    search = dict(n_lhs=4, refine_batches=1, population=4)
    c = AC.calibrate_p1(data, folder, holdout=True, ranges=ranges, search=search,
                        repetitions=3, eval_seed=2)
    cal_idx, held = AC.holdout_split(data)
    assert c["blocks"] == cal_idx.tolist() and c["held_out"] == held.tolist()
    assert c["n_evaluations"] == 8 and c["objective"] == "crps_m"
    assert c["best_errors"]["objective"] == c["best_errors"]["crps_m"] == min(
        h["objective"] for h in c["history"])
    # the calibration saw only its half: its evaluator on that half gives the same CRPS
    from simulator.scene import scene_from_dict

    sub = data.subset(cal_idx)
    scene = scene_from_dict(A.calibration_scene(sub, folder / A.DATA_FILES[0],
                                                folder / A.DATA_FILES[1]))
    again = calibration.scene_evaluator(scene, A.calibration_target(sub), repetitions=3,
                                        seed=2, weights=AC.OBJECTIVES["crps_m"])(
        c["best_parameters"])
    assert again["crps_m"] == pytest.approx(c["best_errors"]["crps_m"], rel=1e-12)
    mapping, params = AC.split_calibrated(c["best_parameters"])
    assert params == {"stop_speed": c["best_parameters"]["stop_speed"]}
    held_report = AC.holdout_report(data, held, mapping, params, events=3, seed=1,
                                    out=tmp_path / "o")
    assert held_report["blocks"] == len(held)
    run = held_report["runs"]["calibrated"]
    # the held-out half was never calibrated on: its verdict is the validation, against the
    # uncalibrated targets, under a key that says so (and no in-sample reading of it)
    assert set(run) & {"within_targets", "in_sample_fit"} == set()
    assert run["held_out_validation"] == dict(uncalibrated_targets=M.verdicts(run),
                                              blocks=len(held))
    assert held_report["perfect_model"]["n"] == len(held)
    assert (tmp_path / "o" / "report_holdout.json").exists()
    assert (tmp_path / "o" / "pit_holdout.png").exists()
    with pytest.raises(ParameterError, match="objective must be one of"):
        AC.calibrate_p1(data, folder, objective="rmse")
    with pytest.raises(ParameterError, match="unknown calibration parameters"):
        AC.calibrate_p1(data, folder, ranges={"grip": [0, 1]})


def test_cli_calibrate_holdout(data, tmp_path, capsys):
    write_data_folder(tmp_path / "authume", data)
    out = tmp_path / "report"
    args = ["authume-report", "--data", str(tmp_path / "authume"), "--out", str(out),
            "--events", "2", "--calibrate", "--holdout", "--repetitions", "2", "--n-lhs", "3",
            "--refine-batches", "0", "--range", "kna@2=15:25", "--no-figures"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert ("VALIDATION (held-out half, 6 blocks not calibrated on; the uncalibrated "
            "targets)") in text
    assert "IN-SAMPLE FIT (all 12 blocks, 6 of them calibrated on; not a validation)" in text
    assert "uncalibrated targets (the validation): " in text
    assert "objective crps_m on 6 blocks (the calibration half)" in text
    summary = json.loads((out / "calibration.json").read_text())
    assert summary["n_evaluations"] == 3 and "kna@2" in summary["best_parameters"]
    assert summary["ranges"]["kna@2"] == [15.0, 25.0]
    assert set(summary["best_parameters"]) == set(AC.CALIBRATION_RANGES) | {"kna@2"}
    held = json.loads((out / "report_holdout.json").read_text())
    assert held["blocks"] == 6 and "calibrated" in held["runs"]
    v = held["runs"]["calibrated"]["held_out_validation"]["uncalibrated_targets"]
    assert summary["held_out_validation"]["verdict"] == v
    assert summary["held_out_validation"]["perfect_model"] == held["perfect_model"]
    fit = summary["in_sample_fit"]
    assert fit["blocks"] == 12 and fit["fitted_blocks"] == 6
    full = json.loads((out / "report_calibrated.json").read_text())["runs"]["calibrated"]
    assert {k: fit[k] for k in full["in_sample_fit"]} == full["in_sample_fit"]
    assert fit["calibrated"] == full
    assert full["in_sample_fit"]["fitted_blocks"] == 6 and "within_targets" not in full
    assert (out / "calibrated_mapping.yaml").exists() and (out / "report_calibrated.json").exists()


def test_cli_calibrate_without_holdout_has_no_validation(data, tmp_path, capsys):
    """Calibrated on every block: the report on them is an in-sample fit and says so; there
    is no validation verdict."""
    write_data_folder(tmp_path / "authume", data)
    out = tmp_path / "report"
    args = ["authume-report", "--data", str(tmp_path / "authume"), "--out", str(out),
            "--events", "2", "--calibrate", "--repetitions", "2", "--n-lhs", "3",
            "--refine-batches", "0", "--range", "kna@2=15:25", "--no-figures"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "IN-SAMPLE FIT (all 12 blocks, 12 of them calibrated on; not a validation)" in text
    assert "NO VALIDATION: every block was calibrated on" in text and "VALIDATION (" not in text
    assert "uncalibrated targets (in-sample fit): " in text
    assert "uncalibrated targets (the validation)" not in text
    summary = json.loads((out / "calibration.json").read_text())
    assert summary["held_out_validation"] is None
    assert summary["in_sample_fit"]["fitted_blocks"] == 12
    assert not (out / "report_holdout.json").exists()


def test_the_noise_floor_of_eq_4_21_shrinks_with_the_sample():
    rng = np.random.default_rng(8)
    r = rng.normal(40.0, 8.0, 2000)
    small, large = M.epsilon_noise(r, 41), M.epsilon_noise(r, 1000)
    assert 0 < large["median"] < small["median"] / 5 and small["median"] <= small["p90"]
    draws = np.random.default_rng(0)
    by_hand = [calibration.epsilon(calibration.ecdf_curve(r),
                                   calibration.ecdf_curve(draws.choice(r, 41)))
               for _ in range(3)]
    assert M.epsilon_noise(r, 41, draws=3)["median"] == pytest.approx(np.median(by_hand))


# ---- the perfect model's pass rates -------------------------------------------------------
def _field_like(n, seed=3):
    """n stops of a bench / floor-like field (m) south of the origin (0, 0), their zones."""
    rng = np.random.default_rng(seed)
    bench = rng.random(n) < 0.5
    runout = np.where(bench, rng.normal(40.0, 2.0, n), rng.normal(60.0, 5.0, n))
    stops = np.stack([rng.normal(0.0, 6.0, n), -runout], axis=1)
    return stops, np.where(bench, "bench", "floor")


def test_the_perfect_model_pass_rates_are_rates_and_drop_when_the_field_shrinks():
    stops, zones = _field_like(41)
    big = M.perfect_model(stops, (0.0, 0.0), zones, m=1640)
    small = M.perfect_model(stops, (0.0, 0.0), zones, m=1640, n=10)
    assert big["n"] == 41 and small["n"] == 10 and big["m"] == 1640
    assert big["replicates"] == 400
    assert big["bandwidth_m"] == pytest.approx(M.smoothing_bandwidth(np.hypot(*stops.T)))
    for r in (big, small):
        assert set(r["uncalibrated"]) == {"p50", "spread", "ks", "lateral", "all"}
        assert set(r["calibrated"]) == {"p50", "spread", "ks", "zones", "all"}
        for rates in (r["uncalibrated"], r["calibrated"]):
            assert all(0.0 < v <= 1.0 for v in rates.values()), rates
            assert rates["all"] <= min(v for k, v in rates.items() if k != "all")
    # each rate a mean of 400 Bernoulli outcomes: SE <= 0.025, of a difference <= 0.035
    se = 0.5 / np.sqrt(400) * np.sqrt(2)
    assert small["uncalibrated"]["all"] < big["uncalibrated"]["all"] - 3 * se
    assert small["calibrated"]["all"] < big["calibrated"]["all"] - 3 * se
    assert small["calibrated"]["ks"] < big["calibrated"]["ks"] - 3 * se
    # fixed seed: the same rates again; another seed, other draws
    assert M.perfect_model(stops, (0.0, 0.0), zones, m=1640) == big
    assert M.perfect_model(stops, (0.0, 0.0), zones, m=1640, seed=1) != big
    with pytest.raises(ParameterError, match="one zone per stop"):
        M.perfect_model(stops, (0.0, 0.0), zones[:-1], m=1640)
    with pytest.raises(ParameterError, match="n >= 2"):
        M.perfect_model(stops, (0.0, 0.0), zones, m=1640, n=1)


def test_a_perfect_model_passes_the_ks_target_95_percent_of_the_time():
    """The KS target is the exact 95 % critical value: with a large simulated sample (the
    two-sample widening sqrt(1 + n / m) = 1.001) a perfect model passes it 95 % of the time,
    within 3 SE of 1,000 replicates; the median target, whose tolerance is wide, nearly
    always."""
    stops, zones = _field_like(41)
    r = M.perfect_model(stops, (0.0, 0.0), zones, m=20000, replicates=1000, seed=2)
    se = np.sqrt(0.95 * 0.05 / 1000)
    assert abs(r["uncalibrated"]["ks"] - 0.95) < 3 * se, r
    assert r["uncalibrated"]["p50"] > 0.95


def test_the_report_shows_each_verdict_s_perfect_model_pass_rate(data, tmp_path):
    r = A.authume_report(data, events=3, seed=2, out=tmp_path, figures=False)
    f = r["field"]
    expected = M.perfect_model(data.stops, data.release_point, M.field_zone_labels(data, f),
                               m=3 * data.n_blocks)
    assert r["perfect_model"] == expected and expected["n"] == data.n_blocks
    assert json.loads((tmp_path / "report.json").read_text())["perfect_model"] == expected
    text = (tmp_path / "report.txt").read_text()
    pu = expected["uncalibrated"]
    lib = r["runs"]["library"]["within_targets"]
    assert (f"[{'ok' if lib['ks'] else 'FAIL'}; perfect {100 * pu['ks']:.0f} %]") in text
    assert f"a perfect model passes all four {100 * pu['all']:.0f} % of the time" in text
    assert "perfect model (the field's own distribution, smoothed bootstrap" in text


def test_the_zone_intervals_cover_all_three_shares_95_percent_of_the_time():
    """Bonferroni: each share's Wilson interval at 1 - 0.05 / 3; all three cover their true
    shares >= 95 % of the time (within 3 SE of 4,000 multinomial draws) at P1's shares and n
    of the field and of a held-out half, where the plain 95 % intervals together do not."""
    rng = np.random.default_rng(1)
    shares = (0.05, 0.49, 0.46)
    se = np.sqrt(0.95 * 0.05 / 4000)

    def family_wise(n, z):
        counts = rng.multinomial(n, shares, 4000)
        return np.mean([all(lo <= p <= hi for p, (lo, hi) in
                            zip(shares, (D.wilson_interval(int(k), n, z=z) for k in row),
                                strict=True)) for row in counts])

    for n in (41, 20):
        assert family_wise(n, M.ZONE_Z) >= 0.95 - 3 * se
        assert family_wise(n, D.Z975) < 0.95 - 3 * se
