"""Free flight against the closed-form parabola; contacts within tolerance, never below ground."""

import numpy as np
import pytest
from sim_scenes import SMOOTH, plane

from simulator import Releases, SimulationParams, simulate

G = 9.81


@pytest.mark.parametrize("adaptive", [False, True])
def test_free_flight_is_the_closed_form_parabola(adaptive):
    # flat ground far below: the first arc is free flight from the release point
    t = plane(0.0, nx=400, ny=20, cs=1.0)
    v0 = (12.0, 0.0, 8.0)
    rel = Releases(
        [[5.0, 10.0]],
        volumes=[1.0],
        height=50.0,
        velocity=v0,
        jitter=0.0,
        speed_jitter=0.0,
        spin_jitter=0.0,
    )
    p = SimulationParams(default_material=SMOOTH, adaptive=adaptive)
    r = simulate(t, rel, p, fragmentation=False, seed=1, n_releases=1, keep_trajectories=1)
    tr = r.trajectories[0]
    x0, y0, z0 = tr[0]
    assert z0 == pytest.approx(50.0)
    # points up to the first contact: z(x) from the parabola
    first = np.flatnonzero(tr[:, 2] - 0.0 < 0.011)[0]
    arc = tr[: first + 1]
    tt = (arc[:, 0] - x0) / v0[0]
    z_exact = z0 + v0[2] * tt - 0.5 * G * tt**2
    np.testing.assert_allclose(arc[:, 2], z_exact, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arc[:, 1], y0, atol=1e-12)
    # the contact point: the analytic landing time, within the tolerance on the positive side
    t_land = (v0[2] + np.sqrt(v0[2] ** 2 + 2 * G * z0)) / G
    x_land = x0 + v0[0] * t_land
    zc = arc[-1, 2]
    assert 0.0 <= zc < 0.01
    # height tolerance translates into a horizontal position error <= tol * vx/|vz|
    vz_land = v0[2] - G * t_land
    assert abs(arc[-1, 0] - x_land) <= 0.01 * v0[0] / abs(vz_land) + 1e-9
    if adaptive:
        assert len(arc) < t_land / p.dt / 3  # long safe steps high above the ground


@pytest.mark.parametrize("slope", [0.0, 10.0, 25.0, 40.0, 55.0, 70.0])
def test_never_below_ground_on_planes(slope):
    t = plane(slope, nx=150, ny=40, cs=1.0)
    rel = Releases(
        [[10.0, 20.0]],
        volumes=[0.5, 2.0],
        height=3.0,
        velocity=(2.0, 0.0, 0.0),
        jitter=1.0,
        speed_jitter=0.5,
        spin_jitter=0.5,
    )
    p = SimulationParams(max_time=30.0, min_fragment_volume=2e-2)
    r = simulate(t, rel, p, fragmentation=True, seed=3, n_releases=6, keep_trajectories=6)
    assert r.trajectories
    for tr in r.trajectories:
        h = tr[:, 2] - t.height_at(tr[:, 0], tr[:, 1])
        ok = np.isfinite(h)
        assert np.all(h[ok] >= -1e-9), h[ok].min()
    d = r.deposits
    inside = d["status"] != 2
    hd = d["z"][inside] - t.height_at(d["x"][inside], d["y"][inside])
    assert np.all(hd >= -1e-9)
    stopped = d["status"] == 0
    hs = d["z"][stopped] - t.height_at(d["x"][stopped], d["y"][stopped])
    assert np.all(hs < 0.01 + 1e-9)  # stopped blocks rest within the contact tolerance


def test_contact_on_a_slope_matches_the_analytic_intersection():
    # vertical drop onto a 30 degree plane: z_plane(x) = (L - x) tan(30)
    t = plane(30.0, nx=100, ny=20, cs=1.0)
    rel = Releases(
        [[40.5, 10.0]], volumes=[1.0], height=7.0, jitter=0.0, speed_jitter=0.0, spin_jitter=0.0
    )
    r = simulate(
        t,
        rel,
        SimulationParams(default_material=SMOOTH, adaptive=True),
        fragmentation=False,
        seed=0,
        n_releases=1,
        keep_trajectories=1,
    )
    tr = r.trajectories[0]
    h = tr[:, 2] - t.height_at(tr[:, 0], tr[:, 1])
    k = np.flatnonzero(h < 0.01)[0]  # first contact
    assert tr[k, 0] == pytest.approx(40.5, abs=1e-12)
    assert 0.0 <= h[k] < 0.01


def test_step_counters_and_flight_time():
    t = plane(35.0, nx=120, ny=20)
    rel = Releases([[5.0, 10.0]], volumes=[1.0], height=1.0)
    r = simulate(t, rel, fragmentation=False, seed=2, n_releases=5)
    s = r.stats
    assert s["steps"] > 0 and s["impacts"] > 0 and s["fragments"] == 5
    assert s["flight_time"] > 0


def test_adaptive_steps_never_miss_ground_on_rough_terrain():
    # bumpy terrain: the adaptive bound must hold where the slope changes from cell to cell
    from simulator import Terrain

    rng = np.random.default_rng(7)
    nx, ny = 120, 40
    x = np.arange(nx) + 0.5
    z = np.tile((nx - x) * 0.6, (ny, 1)) + rng.normal(0, 0.8, (ny, nx))
    t = Terrain.from_array(z, origin_x=0, origin_y=ny, crs="EPSG:2056")
    rel = Releases([[8.0, 20.0]], volumes=[1.0, 0.2], height=4.0, velocity=(3.0, 0.0, 2.0))
    p = SimulationParams(max_time=40.0, min_fragment_volume=1e-2)
    r = simulate(t, rel, p, fragmentation=True, seed=1, n_releases=8, keep_trajectories=8)
    worst = 0.0
    for tr in r.trajectories:
        h = tr[:, 2] - t.height_at(tr[:, 0], tr[:, 1])
        worst = min(worst, np.nanmin(h))
    assert worst >= -1e-9
    # and the adaptive run took fewer steps than dt stepping would
    assert r.stats["steps"] < r.stats["flight_time"] / p.dt
