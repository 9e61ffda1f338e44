"""Ejection cone (Hall's method): within theta/2 of the axis and uniform on the cap."""

import math

import numpy as np
import pytest

from simulator import _trajectory as K


@pytest.mark.parametrize("aperture", [10.0, 83.0, 150.0, 180.0])
def test_cone_directions_uniform_on_the_cap(aperture):
    rng = np.random.default_rng(12345)  # test input only
    n = 40000
    axis = np.array([0.3, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    d = K._cone_directions(axis, aperture, rng.random((n, 2)))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    c = d @ axis
    half = math.radians(aperture / 2)
    assert c.min() >= math.cos(half) - 1e-12
    # uniform on the cap <=> cos(angle) uniform on [cos(half), 1]: KS distance
    u = np.sort((1 - c) / (1 - math.cos(half)))
    ks = np.max(np.abs(u - (np.arange(1, n + 1) - 0.5) / n))
    assert ks < 1.63 / math.sqrt(n)  # 1 % critical value
    # azimuth uniform around the axis
    e1 = np.cross(axis, [0, 0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = np.arctan2(d @ e2, d @ e1)
    hist, _ = np.histogram(phi, bins=12, range=(-math.pi, math.pi))
    chi2 = np.sum((hist - n / 12) ** 2 / (n / 12))
    assert chi2 < 24.7  # 11 dof, 1 %
    # mean direction is the axis
    m = d.mean(axis=0)
    assert np.dot(m / np.linalg.norm(m), axis) > 0.999


def test_cone_along_minus_z_axis():
    u = np.array([[0.0, 0.0], [1 - 1e-16, 0.25]])
    d = K._cone_directions(np.array([0.0, 0.0, -1.0]), 60.0, u)
    np.testing.assert_allclose(d[0], [0, 0, -1.0], atol=1e-12)
    assert d[1] @ np.array([0, 0, -1.0]) == pytest.approx(math.cos(math.radians(30)), rel=1e-9)
