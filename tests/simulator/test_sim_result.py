"""Result object: rasters, summary, persistence, memory that grows only with outputs."""

import json

import numpy as np
import pytest
from sim_scenes import profile

from simulator import (
    ControlLine,
    Material,
    Releases,
    SimulationParams,
    SimulationResult,
    Terrain,
    simulate,
)


def _run(n=8, **kw):
    t = profile(40.0, 40.0, 40.0, ny=30)
    rel = Releases([[3.0, 15.0]], volumes=[1.0], height=2.0)
    return t, simulate(
        t,
        rel,
        SimulationParams(min_fragment_volume=1e-3, tracking="full"),
        control_lines=[ControlLine([[45.0, 0.5], [45.0, 29.5]])],
        seed=1,
        n_releases=n,
        **kw,
    )


def test_rasters_and_summary():
    t, r = _run()
    ras = r.rasters
    assert set(ras) == {
        "passages",
        "reach_count",
        "max_energy",
        "max_height",
        "deposit_count",
        "deposit_volume",
    }
    for v in ras.values():
        assert v.shape == t.shape
    # passages and deposit counts are real fragments (weights); reach counts releases
    assert ras["passages"].dtype == np.float64 and ras["reach_count"].dtype == np.int64
    assert ras["deposit_count"].sum() == pytest.approx(r.deposits["weight"].sum())
    assert np.isclose(
        ras["deposit_volume"].sum(), (r.deposits["volume"] * r.deposits["weight"]).sum()
    )
    assert np.all(ras["reach_count"] <= r.n_releases)
    assert np.all(ras["reach_count"] <= ras["passages"])
    rp = r.reach_probability()
    assert rp.max() <= 1.0 and rp.max() == 1.0  # the source cell is always reached
    s = r.summary()
    json.dumps(s)
    assert s["fragment_count"] == len(r.deposits)
    assert s["runout_m"]["min"] <= s["runout_m"]["p50"] <= s["runout_m"]["max"]
    assert sum(s["rbsd"]["counts"]) == len(r.deposits)
    assert abs(s["total_volume_m3"] - 8.0) < 1e-9
    assert "deposit_centre_of_gravity" in s and 0 in s["control_lines"]
    assert s["status"]["stopped"] + s["status"]["exited"] + s["status"]["limit"] + s["status"][
        "stopped_by_fence"
    ] == len(r.deposits)


def test_npz_round_trip(tmp_path):
    t, r = _run(3, keep_trajectories=1)
    r.save_npz(tmp_path / "r.npz")
    q = SimulationResult.load_npz(tmp_path / "r.npz")
    assert q.deposits.tobytes() == r.deposits.tobytes()
    assert q.crossings.tobytes() == r.crossings.tobytes()
    for k in r.rasters:
        np.testing.assert_array_equal(q.rasters[k], r.rasters[k])
    assert q.transform == r.transform and q.crs == r.crs
    assert len(q.trajectories) == len(r.trajectories)
    assert q.summary()["fragment_count"] == r.summary()["fragment_count"]


def test_memory_grows_with_outputs_not_steps():
    # the same single deposit per release whether a block flies 1 s or 20 s
    z = np.tile(np.linspace(2000.0, 0.0, 200), (20, 1))
    t = Terrain.from_array(z, origin_x=0, origin_y=20, cell_size=1.0, crs="EPSG:2056")
    rel = Releases([[5.0, 10.0]], volumes=[1.0], height=1.0)
    p = SimulationParams(default_material=Material(kna=19.5), max_time=2.0, adaptive=False)
    short = simulate(t, rel, p, fragmentation=False, seed=0, n_releases=50)
    p.max_time = 40.0
    long = simulate(t, rel, p, fragmentation=False, seed=0, n_releases=50)
    assert long.stats["steps"] > 5 * short.stats["steps"]
    assert long.stats["buffer_bytes"] == short.stats["buffer_bytes"]


def test_landcover_materials():
    t0 = profile(40.0, 40.0, 40.0, ny=20)
    lc = np.zeros(t0.shape, dtype=int)
    lc[:, 40:] = 7  # a "forest" on the runout
    t = Terrain(t0.elevation, t0.transform, t0.crs, landcover=lc)
    rel = Releases([[3.0, 10.0]], volumes=[1.0], height=2.0)
    sticky = Material(kna=2.0, kn_max=0.2, et05=0.5)
    p_plain = SimulationParams()
    p_lc = SimulationParams(materials={7: sticky})
    a = simulate(t, rel, p_plain, fragmentation=False, seed=3, n_releases=20)
    b = simulate(t, rel, p_lc, fragmentation=False, seed=3, n_releases=20)
    assert np.median(b.deposits["runout"]) < np.median(a.deposits["runout"])
