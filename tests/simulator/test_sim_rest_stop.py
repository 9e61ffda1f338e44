"""The rest rule below the stop speed and the per-block lever scale (docs/adr/0021): a slow
block on ground steeper than its rolling-resistance angle goes on, on gentle ground it stops;
the criterion by hand; both options off are the kernel without them (bit for bit); the kernel
matches the pure-Python reference with them on; the blocks' lever scales replace the
material's eccentricity, scaled by the material's ``lever_share``; bad values refused."""

import dataclasses
import math

import numpy as np
import pytest
from helpers import compare_with_reference
from sim_scenes import plane, profile

from simulator import Material, ParameterError, Releases, SimulationParams, materials, simulate
from simulator import _trajectory as K

FLAT = Material(rolling_friction=0.2, deviation=0.0, slope_var=0.0, aspect_var=0.0)


def _normal(slope_deg):
    b = math.radians(slope_deg)
    return np.array([math.sin(b), 0.0, math.cos(b)])


@pytest.mark.parametrize("slope, mu, rests", [(10.0, 0.2, 1), (12.0, 0.2, 0), (30.0, 0.5, 0),
                                               (30.0, 0.6, 1), (0.0, 0.01, 1), (45.0, 1.0, 1)])
def test_a_block_can_rest_where_the_slope_is_not_steeper_than_its_angle(slope, mu, rests):
    # tan(11.3 deg) = 0.2, tan(26.6 deg) = 0.5, tan(31 deg) = 0.6, tan(45 deg) = 1 (equal: rests)
    assert K._can_rest(_normal(slope), mu) == rests


def _dropped(slope_deg, rest_stop, material=FLAT, n=5, **kw):
    """Blocks let go 1 cm above a plane (they land below stop_speed): their deposits."""
    t = plane(slope_deg, 200, 30)
    rel = Releases([[20.0, 15.0]], volumes=[0.5], height=0.01, jitter=0.0, speed_jitter=0.0,
                   spin_jitter=0.0)
    p = SimulationParams(block_sigma=0.0, default_material=material, rest_stop=rest_stop, **kw)
    return simulate(t, rel, p, fragmentation=False, seed=1, n_releases=n).deposits


def test_a_slow_block_on_a_steep_slope_goes_on():
    today = _dropped(30.0, False)
    assert np.all(today["status"] == 0) and np.allclose(today["x"], 20.0, atol=0.1)
    rest = _dropped(30.0, True)                       # tan 30 deg = 0.58 > mu_r 0.2
    assert np.all(rest["x"] > 150.0)                  # rolled down the plane (off its end)


def test_a_slow_block_on_gentle_ground_stops_as_today():
    today, rest = _dropped(5.0, False), _dropped(5.0, True)     # tan 5 deg = 0.09 < 0.2
    assert np.all(rest["status"] == 0)
    assert today.tobytes() == rest.tobytes()


def test_the_rolling_roughness_and_a_high_coefficient_hold_a_block_too():
    # mu_r = 0.2 + 0.3 / R (R = 0.49 m for 0.5 m3): 0.81 > tan 30 deg; mu_r 0.7 alone too
    rough = dataclasses.replace(FLAT, rolling_roughness=0.3)
    assert np.allclose(_dropped(30.0, True, rough)["x"], 20.0, atol=0.1)
    assert np.allclose(_dropped(30.0, True, dataclasses.replace(FLAT, rolling_friction=0.7))[
        "x"], 20.0, atol=0.1)


def test_a_block_rolling_up_a_steep_slope_comes_back_down():
    # thrown 3 m/s up a 30 degree plane (it falls towards +x): today it stops near the top of
    # its climb (below stop_speed, or by small hops that do not speed up); with the rule it
    # rolls back down past its start
    t = plane(30.0, 200, 30)
    rel = Releases([[100.0, 15.0]], volumes=[0.5], height=0.01, velocity=(-2.6, 0.0, -1.5),
                   jitter=0.0, speed_jitter=0.0, spin_jitter=0.0)
    x = {}
    for rest in (False, True):
        p = SimulationParams(block_sigma=0.0, default_material=FLAT, rest_stop=rest)
        x[rest] = simulate(t, rel, p, fragmentation=False, seed=1, n_releases=3).deposits["x"]
    assert np.all(x[False] < 100.0) and np.all(x[True] > 150.0), x


def test_roll_on_adds_the_rolling_acceleration_of_one_step_down_the_slope():
    # a block at rest on a 30 degree plane, mu_r 0.2: after one step of 0.01 s it rolls at
    # g (sin 30 - 0.2 cos 30) / 1.4 * 0.01 m/s down the steepest descent, spin rolling
    n = _normal(30.0)                            # falling towards +x: normal (sin, 0, cos)
    v, w = K._roll_on(np.zeros(3), n, 0.4, 0.2, 9.81, 0.01)
    a = 9.81 * (0.5 - 0.2 * math.cos(math.radians(30.0))) / 1.4
    s = np.array([math.cos(math.radians(30.0)), 0.0, -0.5])
    assert v == pytest.approx(tuple(a * 0.01 * s), rel=1e-12, abs=1e-15)
    assert w == pytest.approx(tuple(np.cross(n, v) / 0.4), rel=1e-12, abs=1e-15)
    assert K._roll_on(np.zeros(3), _normal(10.0), 0.4, 0.2, 9.81, 0.01)[0] == (0.0, 0.0, 0.0)


def test_without_rolling_resistance_the_rule_is_todays():
    m = dataclasses.replace(FLAT, rolling_friction=0.0)
    assert _dropped(30.0, True, m).tobytes() == _dropped(30.0, False, m).tobytes()


def _scene():
    t = profile(40.0, 30.0, 40.0, ny=30)
    rel = Releases([[3.0, 15.0]], volumes=[1.0, 0.2, 0.05], height=3.0, jitter=0.5)
    m = materials.get("rockyfor3d-soil4")
    return t, rel, SimulationParams(default_material=m, min_fragment_volume=5e-3)


def test_the_options_off_are_the_kernel_without_them():
    t, rel, p = _scene()
    base = simulate(t, rel, p, fragmentation=True, seed=5, n_releases=6)
    explicit = dataclasses.replace(p, rest_stop=False, default_material=dataclasses.replace(
        p.default_material, lever_share=0.3))                 # no block carries a lever
    zero = Releases(rel.points, volumes=rel.volumes, height=rel.height, jitter=rel.jitter,
                    levers=[0.0, 0.0, 0.0])                   # lever 0: the material's own
    for r in (simulate(t, rel, explicit, fragmentation=True, seed=5, n_releases=6),
              simulate(t, zero, p, fragmentation=True, seed=5, n_releases=6)):
        assert r.deposits.tobytes() == base.deposits.tobytes()
        assert r.stats == base.stats


def test_the_kernel_matches_the_reference_with_both_options_on():
    t = profile(45.0, 25.0, 25.0, ny=20)
    rel = Releases([[2.0, 10.0]], volumes=[1.0, 0.2], height=6.0, jitter=0.3, levers=[1.3, 0.9])
    m = dataclasses.replace(materials.get("rockyfor3d-soil4"), lever_share=0.7)
    p = SimulationParams(min_fragment_volume=5e-3, default_material=m, block_sigma=0.2,
                         rest_stop=True)
    r = compare_with_reference(t, rel, p, True, 3, 4)
    assert r.stats["breaks"] > 0
    compare_with_reference(t, rel, dataclasses.replace(p, stop_speed=1.5), False, 3, 4)


def test_a_blocks_lever_replaces_the_materials_eccentricity():
    t, _, p = _scene()
    m = dataclasses.replace(p.default_material, eccentricity=0.8, lever_share=0.5)
    p = dataclasses.replace(p, default_material=m)
    own = Releases([[3.0, 15.0]], volumes=[1.0, 0.2], height=3.0, levers=[1.6, 1.6])
    same = Releases([[3.0, 15.0]], volumes=[1.0, 0.2], height=3.0)  # 0.8 = 0.5 x 1.6
    a = simulate(t, own, dataclasses.replace(p, default_material=dataclasses.replace(
        m, eccentricity=0.0)), fragmentation=True, seed=2, n_releases=5).deposits
    b = simulate(t, same, p, fragmentation=True, seed=2, n_releases=5).deposits
    assert a.tobytes() == b.tobytes()
    c = simulate(t, own, dataclasses.replace(p, default_material=dataclasses.replace(
        m, lever_share=1.0)), fragmentation=True, seed=2, n_releases=5).deposits
    assert c.tobytes() != a.tobytes()


@pytest.mark.parametrize("bad", [[-0.1, 1.0], [1.0], [float("nan"), 1.0]])
def test_bad_levers_are_refused(bad):
    with pytest.raises(ParameterError, match="levers"):
        Releases([[0.0, 0.0]], volumes=[1.0, 0.5], levers=bad)


@pytest.mark.parametrize("bad", [-0.1, 1.1, float("nan")])
def test_a_bad_lever_share_is_refused(bad):
    with pytest.raises(ParameterError, match="lever_share"):
        Material(lever_share=bad)
