"""Fences (stop / break through / overfly) and control-line crossings on scenes built for it."""

import numpy as np
import pytest
from sim_scenes import SMOOTH, plane, profile

from simulator import (
    STATUS_FENCE,
    ControlLine,
    Fence,
    Releases,
    SimulationParams,
    simulate,
)


def _straight_scene():
    # every block moves monotonically towards +x, at constant y (no roughness, no side spin)
    t = plane(30.0, nx=120, ny=30, cs=1.0)
    rel = Releases(
        [[5.0, 15.0], [5.0, 10.0]],
        volumes=[1.0],
        height=0.5,
        velocity=(1.0, 0.0, 0.0),
        jitter=0.0,
        speed_jitter=0.0,
        spin_jitter=0.0,
    )
    return t, rel


def _fence_at(x, height, kj):
    return Fence(np.array([[x, 0.5], [x, 29.5]]), height=height, capacity_kj=kj)


def test_fence_stops_a_block_under_its_capacity():
    t, rel = _straight_scene()
    p = SimulationParams(default_material=SMOOTH)
    r = simulate(
        t, rel, p, fences=[_fence_at(60.0, 50.0, 1e9)], fragmentation=False, seed=1, n_releases=2
    )
    assert np.all(r.deposits["status"] == STATUS_FENCE)
    np.testing.assert_allclose(r.deposits["x"], 60.0, atol=1e-9)
    ev = r.fence_events
    assert len(ev) == 2 and np.all(ev["outcome"] == 0) and np.all(ev["fence"] == 0)
    assert np.all(ev["energy"] > 0) and np.all(ev["energy"] < 1e12)


def test_fence_broken_through_loses_its_capacity():
    t, rel = _straight_scene()
    p = SimulationParams(default_material=SMOOTH)
    base = simulate(
        t,
        rel,
        p,
        fragmentation=False,
        seed=1,
        n_releases=1,
        control_lines=[ControlLine([[60.0 + 1e-6, 0.5], [60.0 + 1e-6, 29.5]])],
    )
    e_free = base.crossings["energy"][0]
    cap = 0.3 * e_free / 1e3
    r = simulate(
        t,
        rel,
        p,
        fences=[_fence_at(60.0, 50.0, cap)],
        fragmentation=False,
        seed=1,
        n_releases=1,
        control_lines=[ControlLine([[60.0 + 1e-6, 0.5], [60.0 + 1e-6, 29.5]])],
    )
    ev = r.fence_events
    assert list(ev["outcome"]) == [1]
    assert ev["energy"][0] == pytest.approx(e_free, rel=1e-6)
    # just after the fence the block carries its energy minus the capacity
    assert r.crossings["energy"][0] == pytest.approx(e_free - cap * 1e3, rel=1e-4)
    assert r.deposits["status"][0] != STATUS_FENCE and np.isfinite(r.deposits["x"][0])
    assert r.deposits["x"][0] > 60.0


def test_fence_overflown_above_its_height():
    t, rel = _straight_scene()
    p = SimulationParams(default_material=SMOOTH)
    r = simulate(
        t,
        rel,
        p,
        fences=[_fence_at(60.0, 1e-3, 1e9)],
        fragmentation=False,
        seed=1,
        n_releases=2,
        keep_trajectories=2,
    )
    ev = r.fence_events
    # a block passes a fence 1 mm high only when it flies over it
    assert set(ev["outcome"]) <= {0, 2}
    over = ev[ev["outcome"] == 2]
    assert np.all(over["height"] > 1e-3)
    assert len(over) + np.sum(r.deposits["status"] == STATUS_FENCE) >= 1


def test_disabled_fence_is_ignored():
    t, rel = _straight_scene()
    f = _fence_at(60.0, 50.0, 1e9)
    f.enabled = False
    r = simulate(
        t,
        rel,
        SimulationParams(default_material=SMOOTH),
        fences=[f],
        fragmentation=False,
        seed=1,
        n_releases=2,
    )
    assert len(r.fence_events) == 0 and not np.any(r.deposits["status"] == STATUS_FENCE)


def test_control_line_crossings_counted_exactly():
    t = profile(35.0, 60.0, 60.0, ny=40)
    pts = [[x, 20.0] for x in np.linspace(3.0, 56.0, 15)]
    rel = Releases(
        pts,
        volumes=[1.0],
        height=1.0,
        velocity=(1.0, 0.0, 0.0),
        jitter=0.0,
        speed_jitter=0.0,
        spin_jitter=0.0,
    )
    # no roughness and no side spin: every block goes straight down the fall line
    p = SimulationParams(default_material=SMOOTH)
    xs = [20.0, 45.0, 62.0, 75.0, 90.0]
    lines = [ControlLine([[x, 0.5], [x, 12.0], [x, 39.5]]) for x in xs]  # 2 segments each
    n = 60
    r = simulate(t, rel, p, control_lines=lines, fragmentation=False, seed=11, n_releases=n)
    d, c = r.deposits, r.crossings
    assert np.all(d["y"] == pytest.approx(20.0, abs=1e-9))
    assert np.all(d["x"] > 62.0) and np.any(d["x"] > 75.0) and np.any(d["x"] < 90.0)
    for li, x in enumerate(xs):
        got = c[c["line"] == li]
        x_start = np.asarray(pts)[d["release"] % len(pts), 0]
        expected = np.sum((x_start < x) & (d["x"] > x))
        assert len(got) == expected, (x, len(got), expected)
        # one crossing per release, at chainage y - 0.5
        assert len(np.unique(got["release"])) == len(got)
        np.testing.assert_allclose(got["chainage"], 20.0 - 0.5, atol=1e-9)
        assert np.all(got["height"] >= -1e-9)
        assert np.all(got["energy"] > 0) and np.all(got["vx"] > 0)
    # later lines are crossed later
    for k in range(n):
        tt = c["time"][c["release"] == k]
        assert np.all(np.diff(tt) > 0)


def test_crossing_fields_match_the_state_on_a_vertical_drop_line():
    # a block flying over flat ground crosses a line: height and speed from the parabola
    t = plane(0.0, nx=200, ny=20)
    rel = Releases(
        [[5.0, 10.0]],
        volumes=[1.0],
        height=20.0,
        velocity=(10.0, 0.0, 0.0),
        jitter=0.0,
        speed_jitter=0.0,
        spin_jitter=0.0,
    )
    r = simulate(
        t,
        rel,
        SimulationParams(default_material=SMOOTH),
        control_lines=[ControlLine([[15.0, 1.0], [15.0, 19.0]])],
        fragmentation=False,
        seed=0,
        n_releases=1,
    )
    c = r.crossings
    assert len(c) == 1
    tt = 1.0
    assert c["time"][0] == pytest.approx(tt, rel=1e-12)
    assert c["height"][0] == pytest.approx(20.0 - 0.5 * 9.81 * tt * tt, rel=1e-12)
    assert c["vz"][0] == pytest.approx(-9.81 * tt, rel=1e-12)
    m = 2650.0
    assert c["energy"][0] == pytest.approx(0.5 * m * (100 + (9.81 * tt) ** 2), rel=1e-12)
    assert c["chainage"][0] == pytest.approx(9.0)
    assert c["volume"][0] == 1.0 and c["radius"][0] == pytest.approx((3 / (4 * np.pi)) ** (1 / 3))


def test_fences_with_fragmentation_keep_volume():
    t = profile(40.0, 50.0, 50.0, ny=30)
    rel = Releases([[3.0, 15.0]], volumes=[1.0, 1.0], height=5.0)
    r = simulate(
        t,
        rel,
        SimulationParams(tracking="full"),
        fences=[_fence_at(55.0, 3.0, 50.0)],
        fragmentation=True,
        seed=4,
        n_releases=5,
    )
    d = r.deposits
    for k in range(5):
        assert d["volume"][d["release"] == k].sum() == pytest.approx(2.0, rel=1e-12)
    assert len(r.fence_events) > 0
    assert np.all(np.isfinite(d["x"]))
