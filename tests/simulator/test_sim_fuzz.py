"""Property tests over random terrains, parameters and releases (Hypothesis): whatever the
input the simulator accepts, it ends, never produces NaN, keeps volume, and repeats itself."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from simulator import (
    STATUS_LIMIT,
    ControlLine,
    Fence,
    Material,
    Releases,
    SimulationParams,
    Terrain,
    simulate,
)


@st.composite
def terrains(draw):
    """A small random DEM: a tilted plane plus random bumps and steps, maybe with nodata
    holes; 1-5 m cells."""
    ny = draw(st.integers(4, 24))
    nx = draw(st.integers(4, 24))
    cs = draw(st.sampled_from([1.0, 2.0, 5.0]))
    slope = draw(st.floats(0.0, 2.5))  # dz/dx, up to 68 degrees
    rough = draw(st.floats(0.0, 3.0))  # m
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    x = np.arange(nx) * cs
    z = 100.0 + (x.max() - x)[None, :] * slope + rough * rng.standard_normal((ny, nx))
    if draw(st.booleans()):
        z[rng.random((ny, nx)) < 0.1] = np.nan
        z[:, :2] = 100.0 + (x.max() - x[:2]) * slope  # keep the source columns on ground
    return Terrain.from_array(z, origin_x=0.0, origin_y=ny * cs, cell_size=cs, crs="EPSG:2056")


materials = st.builds(
    Material,
    kna=st.floats(1.0, 40.0),
    knb=st.floats(-2.0, 0.0),
    kn_max=st.floats(0.5, 3.0),
    et05=st.floats(1.0, 100.0),
    slope_var=st.floats(0.0, 1.2),
    aspect_var=st.floats(0.0, 1.2),
    break_ratio=st.floats(0.05, 0.9),
    cone_deg=st.floats(5.0, 170.0),
    energy_loss=st.floats(0.0, 0.9),
    rolling_friction=st.sampled_from([0.0, 0.1, 0.5]),
    rolling_roughness=st.sampled_from([0.0, 0.02]),
)

params = st.builds(
    SimulationParams,
    dt=st.sampled_from([0.005, 0.01, 0.05]),
    stop_speed=st.floats(0.05, 2.0),
    max_impacts=st.integers(10, 400),
    max_time=st.floats(1.0, 30.0),
    min_fragment_volume=st.sampled_from([1e-3, 1e-2]),
    default_material=materials,
    adaptive=st.booleans(),
    tracking=st.sampled_from(["bounded", "full"]),
    fragment_budget=st.sampled_from([4, 64]),
    particle_budget=st.sampled_from([8, 128]),
    dust_budget=st.sampled_from([1, 32]),
    track_volume=st.sampled_from([1e-3, 0.05]),
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    terrain=terrains(),
    p=params,
    volumes=st.lists(st.floats(0.01, 20.0), min_size=1, max_size=3),
    height=st.floats(0.0, 10.0),
    speed=st.floats(0.0, 15.0),
    fragmentation=st.booleans(),
    seed=st.integers(0, 2**64 - 1),
)
def test_any_accepted_input_ends_finite_and_repeatable(
    terrain, p, volumes, height, speed, fragmentation, seed
):
    ny, nx = terrain.shape
    cs = terrain.cell_size
    ys = terrain.bounds[1] + cs * (0.5 + np.arange(min(ny, 3)))
    points = np.column_stack([np.full(len(ys), 0.6 * cs), ys])
    ok = np.isfinite(terrain.height_at(points[:, 0], points[:, 1]))
    points = points[ok] if ok.any() else None
    if points is None:
        return  # no source on ground: simulate() refuses it (tested in test_sim_errors)
    rel = Releases(points, volumes=volumes, height=height, velocity=(speed, 0.0, 0.0))
    width = terrain.bounds[2]
    lines = [ControlLine([[0.7 * width, terrain.bounds[1]], [0.7 * width, terrain.bounds[3]]])]
    fences = [Fence([[0.5 * width, terrain.bounds[1]], [0.5 * width, terrain.bounds[3]]])]
    kw = dict(fences=fences, control_lines=lines, fragmentation=fragmentation, seed=seed)
    r = simulate(terrain, rel, p, n_releases=3, **kw)

    d = r.deposits
    assert len(d) >= 3 * len(volumes) or r.stats["fragments"] >= len(d)
    for name in ("x", "y", "z", "volume", "runout", "weight"):
        assert np.all(np.isfinite(d[name])), name
    assert np.all(d["volume"] > 0) and np.all(d["weight"] >= 1.0)
    for name in ("energy", "chainage", "height", "weight"):
        assert np.all(np.isfinite(r.crossings[name])), name
    for name, raster in r.rasters.items():
        assert np.all(np.isfinite(raster)), name
    # bounded work: no lineage past max_impacts, no fragment past max_time
    # (the impact past max_impacts is counted, then the lineage ends)
    assert r.stats["impacts"] <= (p.max_impacts + 1) * max(1, r.stats["fragments"])
    assert r.stats["flight_time"] <= p.max_time * max(1, r.stats["fragments"]) + 1e-6
    assert np.all((d["status"] >= 0) & (d["status"] <= STATUS_LIMIT))
    # volume: exact in the full simulation; unbiased (so, here, loosely) in bounded tracking
    released = sum(volumes)
    per_release = np.bincount(d["release"], weights=d["volume"] * d["weight"], minlength=3)
    if p.tracking == "full" or not fragmentation:
        np.testing.assert_allclose(per_release, released, rtol=1e-9)
    else:
        assert np.all(per_release > 0)
    # same seed, same bits; and the full mode's fragments all have weight 1
    again = simulate(terrain, rel, dataclasses.replace(p), n_releases=3, **kw)
    assert again.deposits.tobytes() == d.tobytes()
    assert again.crossings.tobytes() == r.crossings.tobytes()
    if p.tracking == "full":
        assert np.all(d["weight"] == 1.0)
