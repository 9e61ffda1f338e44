"""Command line and scene files."""

import csv
import json

import numpy as np
import pytest
import rasterio

from simulator.__main__ import main
from simulator.errors import ParameterError
from simulator.scene import load_scene, profile_terrain

SCENE = """
name: tiny
terrain:
  synthetic:
    kind: profile
    crs: EPSG:2056
    cell_size: 1.0
    width: 30.0
    origin: [2600000.0, 1200030.0]
    segments:
      - {length: 40.0, slope_deg: 40.0}
      - {length: 30.0, slope_deg: 0.0}
releases:
  points: [[2600003.0, 1200015.0]]
  volumes: [1.0]
  height: 1.0
params:
  min_fragment_volume: 0.01
control_lines:
  - {name: trail, coords: [[2600045.0, 1200000.5], [2600045.0, 1200029.5]]}
fences:
  - {coords: [[2600055.0, 1200001.0], [2600055.0, 1200029.0]], height: 2.0, capacity_kj: 50.0}
run: {n_releases: 15, seed: 3, fragmentation: true, keep_trajectories: 2}
"""


def test_run_writes_every_output(tmp_path, capsys):
    sc = tmp_path / "tiny.yaml"
    sc.write_text(SCENE)
    out = tmp_path / "out"
    assert main(["run", str(sc), "--out", str(out)]) == 0
    assert "tiny: 15 releases" in capsys.readouterr().out
    scene = load_scene(sc)
    for name in (
        "passages",
        "reach_count",
        "max_energy",
        "max_height",
        "deposit_count",
        "deposit_volume",
        "reach_probability",
    ):
        with rasterio.open(out / f"{name}.tif") as ds:
            assert ds.crs == scene.terrain.crs
            assert ds.transform == scene.terrain.transform
            assert ds.shape == scene.terrain.shape
    with rasterio.open(out / "reach_probability.tif") as ds:
        rp = ds.read(1)
        assert 0 < rp.max() <= 1.0
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "deposits.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == summary["fragment_count"] > 0
    gj = json.loads((out / "deposits.geojson").read_text())
    assert len(gj["features"]) == len(rows)
    assert gj["crs"]["properties"]["name"].endswith("2056")
    cj = json.loads((out / "crossings.geojson").read_text())
    for f in cj["features"]:
        assert f["geometry"]["coordinates"][0] == pytest.approx(2600045.0)
    assert (out / "trajectories.geojson").exists() and (out / "fence_events.csv").exists()


def test_run_overrides_and_errors(tmp_path, capsys):
    sc = tmp_path / "tiny.yaml"
    sc.write_text(SCENE)
    assert (
        main(
            [
                "run",
                str(sc),
                "--out",
                str(tmp_path / "o"),
                "--releases",
                "3",
                "--seed",
                "1",
                "--no-fragmentation",
            ]
        )
        == 0
    )
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["n_releases"] == 3 and s["fragment_count"] == 3
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENE.replace("volumes: [1.0]", "volumes: [-1.0]"))
    assert main(["run", str(bad), "--out", str(tmp_path / "b")]) == 2
    assert "volume" in capsys.readouterr().err


def test_shipped_scenes_load():
    ex = load_scene("example")
    assert ex.control_lines and ex.fences and ex.run["n_releases"] > 0
    foj = load_scene("foj")
    assert foj.terrain.cell_size == 0.2
    assert len(foj.releases.volumes) == 21
    assert foj.releases.volumes.min() == 0.5 and foj.releases.volumes.max() == 2.25
    m = foj.params.default_material
    assert (m.a1, m.a2, m.b1, m.b2, m.q1, m.q2, m.kna, m.knb, m.et05, m.cone_deg) == (
        0.0031,
        0.7562,
        -1.6125,
        2.4875,
        -0.5125,
        1.0,
        19.54,
        -1.03,
        22.6,
        83.0,
    )
    # the plane is 9 m below the release point, 42.4 degrees, 19 m high
    x, y = foj.releases.points[0]
    assert foj.releases.height == 9.0
    z = foj.terrain.height_at(np.array([12.0, 20.0]), np.array([y, y]))
    assert (z[0] - z[1]) / 8.0 == pytest.approx(np.tan(np.radians(42.4)), rel=1e-3)
    r = foj.simulate(n_releases=1)
    assert abs(r.deposits["volume"].sum() - foj.releases.volumes.sum()) < 1e-9


def test_profile_terrain_and_scene_errors(tmp_path):
    t = profile_terrain(
        [{"drop": 10.0, "slope_deg": 45.0}, {"length": 5.0, "slope_deg": 0}],
        cell_size=0.5,
        width=4.0,
    )
    assert t.height_at(0.25, 2.0) == pytest.approx(9.75)
    assert t.height_at(12.0, 2.0) == pytest.approx(0.0)
    with pytest.raises(ParameterError):
        profile_terrain([{"slope_deg": 10.0}])
    with pytest.raises(ParameterError, match="not found"):
        load_scene(tmp_path / "missing.yaml")
